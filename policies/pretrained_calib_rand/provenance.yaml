# the best MuJoCo pretrain of the calibrated + randomized arm (seed 0: return 61.7, 14.2 deg; seed 1 58.8, 28.8 deg)
run: docs/results/pretrain_fast_calib_rand_s0
arm: calibrated + randomized
trained_in: {sim: mujoco, fluid_config: docs/results/calibrate_refined/fluid.yaml, randomize: true}
command: python -m training.pretrain --sim mujoco --preset fast --total-steps 1000000 --fluid-config docs/results/calibrate_refined/fluid.yaml --randomize --seed 0
env_steps: 1000000
wall_time_s: 3960
committed_in: b7643c4
date: 2026-12-17
