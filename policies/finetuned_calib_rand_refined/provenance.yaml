# pretrained_calib_rand fine-tuned in the LBM at `refined` with the sharp link-wise body (the LBM default) and
# the default fine-tune (anchor towards the pretrained actor)
run: docs/results/finetune_calib_rand_s0_refined_sharp
arm: calibrated + randomized
trained_in: {sim: lbm, resolution: refined, body: sharp, wall: slip, coupling_intervals: 0}
command: python -m transfer.finetune --init docs/results/pretrain_fast_calib_rand_s0 --resolution refined --total-steps 20000
env_steps: 20000
wall_time_s: 9716
committed_in: ba5e167
date: 2026-12-24
