preset: lbm
seed: 1
device: cpu
env:
  sim: lbm
  resolution: refined
total_steps: 20000
n_envs: 1
net_arch:
- 256
- 256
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
finetune:
  init: docs/results/pretrain_fast_calib_rand_s1/model.zip
  init_sha256: b88252c6c0bd904457664450ae3b46bb7f317835b8d1783e326d2a015ae3f563
  init_run: docs/results/pretrain_fast_calib_rand_s1
  init_steps: 1000000
  init_env:
    sim: mujoco
    fluid_config: docs/results/calibrate_refined/fluid.yaml
    randomize: true
  init_preset: fast
  init_seed: 1
  buffer: drop
  critic_warmup: 1000
  learning_rate: 0.0003
  ent_coef: keep
versions:
  python: 3.11.7
  mujoco: 4.1.0
  torch: 2.13.0+cpu
  stable_baselines3: 2.9.2
  gymnasium: 1.4.0
