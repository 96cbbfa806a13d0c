preset: lbm
seed: 1
device: cpu
env:
  sim: lbm
  resolution: refined
  body: sharp
  wall: slip
  coupling_intervals: 0
total_steps: 20000
n_envs: 1
net_arch:
- 256
- 256
torch_threads: 1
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
eval_every: 1000
eval_directions: 8
checkpoint_every: 500
reward:
  w0: 0.005
  w1: 5.0
  w2: 10.0
  w3: 10.0
  w4: 0.0
workers: null
finetune:
  init: docs/results/pretrain_fast_plain_s1/model.zip
  init_sha256: edc3b37c812b1a79bec46261551fe03e2765934a745068fe3bc2f08ebb58c0e0
  init_run: docs/results/pretrain_fast_plain_s1
  init_steps: 1000000
  init_env:
    sim: mujoco
  init_preset: fast
  init_seed: 1
  buffer: drop
  critic_warmup: 1000
  learning_rate: 0.0003
  ent_coef: keep
  anchor_weight: 1.0
  anchor_steps: 3000
versions:
  python: 3.11.7
  mujoco: 4.2.0
  dm-control: 1.0.54
  dm-env: '2.0'
  torch: 2.13.0+cpu
  stable-baselines3: 2.9.2
  gymnasium: 1.4.0
  numpy: 2.4.6
  scipy: 1.17.1
  taichi: 1.7.4
  imageio: 2.38.2
  imageio-ffmpeg: 0.8.2
  matplotlib: 3.11.2
  pillow: 13.0.0
  pyyaml: 6.0.5
  tensorboard: 2.22.0
  rich: 15.0.0
  tqdm: 4.70.2
