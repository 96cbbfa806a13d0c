# the best MuJoCo pretrain of the plain arm (seed 0: evaluation return 52.1, heading error 12.8 deg; seed 1 52.2, 14.2 deg)
run: docs/results/pretrain_fast_plain_s0
arm: plain
trained_in: {sim: mujoco}
command: python -m training.pretrain --sim mujoco --preset fast --total-steps 1000000 --seed 0
env_steps: 1000000
wall_time_s: 3936
committed_in: ce19013
date: 2026-12-17
