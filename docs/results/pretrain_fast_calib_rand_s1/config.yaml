preset: fast
seed: 1
device: cpu
env:
  sim: mujoco
  fluid_config: docs/results/calibrate_refined/fluid.yaml
  randomize: true
total_steps: 1000000
n_envs: 8
net_arch:
- 256
- 256
torch_threads: 2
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
  learning_starts: 2000
eval_every: 10000
eval_directions: 12
checkpoint_every: 50000
versions:
  python: 3.11.7
  mujoco: 4.1.0
  torch: 2.13.0+cpu
  stable_baselines3: 2.9.2
  gymnasium: 1.4.0
