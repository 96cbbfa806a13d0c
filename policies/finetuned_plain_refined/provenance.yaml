# pretrained_plain fine-tuned in the LBM at `refined` with the sharp link-wise body (the LBM default) and the
# default fine-tune (anchor towards the pretrained actor); 4,000 steps in session 22, resumed to 20,000
run: docs/results/finetune_plain_s0_refined_sharp
arm: plain
trained_in: {sim: lbm, resolution: refined, body: sharp, wall: slip, coupling_intervals: 0}
command: python -m transfer.finetune --init docs/results/pretrain_fast_plain_s0 --resolution refined --total-steps 4000 (then --resume --total-steps 20000)
env_steps: 20000
wall_time_s: 10582
committed_in: 616c1a8
date: 2026-12-24
