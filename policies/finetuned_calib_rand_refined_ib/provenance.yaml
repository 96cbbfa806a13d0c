# pretrained_calib_rand fine-tuned in the LBM at `refined` with the body boundary of its time (the immersed
# boundary coupled once per physics step); to be replaced by a fine-tune at the sharp default (issue 28)
run: docs/results/finetune_calib_rand_s0_refined
arm: calibrated + randomized
trained_in: {sim: lbm, resolution: refined, body: ib, wall: no_slip, coupling_intervals: 1}
command: python -m transfer.finetune --init docs/results/pretrain_fast_calib_rand_s0/model.zip --sim lbm --resolution refined --seed 0
env_steps: 20000
wall_time_s: 7636
committed_in: 4b4d6ba
date: 2026-12-17
