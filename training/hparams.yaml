# SAC presets for `python -m training.pretrain` and `transfer.finetune`.
# Any key can be overridden with --config FILE (same structure) or the CLI flags. Every preset also has
# `reward:`, the paper's weights of training.task.RewardWeights (e.g. `reward: {w4: 10}` in --config).
#
# paper: Table I of the paper, one env, one gradient step per env step (~2.5-3 h for 1e6 steps on 2 cores).
# fast:  the same SAC, but 8 envs stepped together and one gradient step per 8 env steps (0.125 updates
#        per sample); MuJoCo samples are cheap, gradient updates are not (see README, "Pretraining speed").
paper:
  total_steps: 1000000
  n_envs: 1
  net_arch: [256, 256]          # actor 17-256-256-5 (tanh-squashed), critics 22-256-256-1
  torch_threads: 2             # +30 % on an idle 2-core machine; use 1 when other jobs share the cores
  sac:
    gamma: 0.99
    buffer_size: 1000000
    batch_size: 256
    learning_rate: 0.0003
    tau: 0.005
    train_freq: 1
    gradient_steps: 1
    target_entropy: -3.0
    ent_coef: auto
    learning_starts: 1000
  eval_every: 10000             # env steps between deterministic evaluations
  eval_directions: 12           # escape directions, evenly spaced over [-180, 180) deg
  checkpoint_every: 50000       # env steps between checkpoints (model + replay buffer)

fast:
  total_steps: 1000000
  n_envs: 8
  net_arch: [256, 256]
  torch_threads: 2             # +30 % on an idle 2-core machine; use 1 when other jobs share the cores
  sac:
    gamma: 0.99
    buffer_size: 1000000
    batch_size: 256
    learning_rate: 0.0003
    tau: 0.005
    train_freq: 1                # one vectorized step = n_envs env steps
    gradient_steps: 1
    target_entropy: -3.0
    ent_coef: auto
    learning_starts: 2000
  eval_every: 10000
  eval_directions: 12
  checkpoint_every: 50000

# lbm:  learning in the high fidelity (from scratch with training.pretrain --sim lbm, and the defaults of
#       transfer.finetune): LBM samples cost seconds per episode, so one gradient step per env step, a
#       smaller buffer (no checkpoint of a 1e6 buffer every few minutes), frequent checkpoints and a cheaper
#       evaluation (8 directions).
lbm:
  total_steps: 20000
  n_envs: 1
  net_arch: [256, 256]
  torch_threads: 2
  sac:
    gamma: 0.99
    buffer_size: 100000
    batch_size: 256
    learning_rate: 0.0003
    tau: 0.005
    train_freq: 1
    gradient_steps: 1
    target_entropy: -3.0
    ent_coef: auto
    learning_starts: 1000
  eval_every: 2000
  eval_directions: 8
  checkpoint_every: 1000
