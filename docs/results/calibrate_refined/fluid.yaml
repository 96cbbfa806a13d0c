# MuJoCo fluid config fitted to LBM rollouts by python -m transfer.calibrate (docs/calibration.md).
# Use: --fluid-config FILE, or gymnasium.make('FishFastStart-v0', fluid_config=FILE).
format: fishstart-fluid/1
fluid: {model: ellipsoid, density: 1000.0, viscosity: 0.001}
groups:
  head:
    fluidcoef: [0.1468621313922163, 0.14282796150370253, 0.7609402287862661, 7.452813106585294, 2.7666366783550567]
    added_inertia: 1.6761783477142056
  body:
    fluidcoef: [0.9873620519004779, 0.6553760930278012, 1.3112988465945894, 7.954448932373253, 6.37396047245494]
    added_inertia: 0.49247609196072073
  tail:
    fluidcoef: [2.085577550110142, 0.03765548494308507, 0.7014610392900138, 2.601053514338294, 7.998963472638065]
    added_inertia: 0.3837858862149874
randomize: {fluid: 0.3, added_inertia: 0.5, kp: 0.2, kd: 0.2, latency_probability: 0.2}
provenance:
  created_by: python -m transfer.calibrate --out runs/calibrate/refined
  lbm:
    options: {resolution: refined}
    config:
      dx: 0.02
      levels: 2
      patch_margin: 6
      lattice: D3Q19
      window: [1.28, 1.04]
      tank: [3.6, 3.6, 0.5]
      nu: 1.0e-06
      rho: 1000.0
      collision: regularized
      smagorinsky: 0.1
      sponge: 0.1
      boundary: far_field
      follow: true
      follow_threshold: 1
      max_surface_speed: 2.0
      max_lattice_speed: 0.2
      ib_iterations: 3
      kernel: roma3
      added_mass: 2.0
      mujoco_substeps: 4
      check_every: 25
      arch: cpu
  rollouts:
    fit:
    - {name: baseline_30deg, kind: baseline, escape_direction_deg: 30.0, heading_deg: 0.0, steps: 50}
    - {name: baseline_150deg, kind: baseline, escape_direction_deg: 150.0, heading_deg: 0.0, steps: 50}
    - {name: random_s0_0, kind: random, escape_direction_deg: 0.0, heading_deg: 0.0, steps: 50, seed: 0, hold_steps: 5}
    - {name: random_s0_2, kind: random, escape_direction_deg: 0.0, heading_deg: 0.0, steps: 50, seed: 2, hold_steps: 5}
    held_out:
    - {name: baseline_90deg, kind: baseline, escape_direction_deg: 90.0, heading_deg: 0.0, steps: 50}
    - {name: random_s0_1, kind: random, escape_direction_deg: 0.0, heading_deg: 0.0, steps: 50, seed: 1, hold_steps: 5}
    - {name: random_s0_3, kind: random, escape_direction_deg: 0.0, heading_deg: 0.0, steps: 50, seed: 3, hold_steps: 5}
  objective: mean over every sample of (|X_mujoco - X_lbm| / 0.32 m)^2 + wrap(psi_mujoco - psi_lbm)^2 (X centre
    of mass, psi heading in rad), recorded actions replayed open loop
  optimizer:
    method: scipy.optimize.least_squares (trf, 2-point, bounds)
    diff_step: 0.001
    max_nfev: 40
    nfev: 40
    njev: 36
    status: 0
    message: The maximum number of function evaluations is exceeded.
    diverged_replays: 0
    bounds:
      fluidcoef: [0.0, 10.0]
      added_inertia: [0.0, 4.0]
    objective_start: 0.6956784348107569
    objective_end: 0.003146489724290263
  errors:
    fit:
      MuJoCo inertia model (the env's default): {rms_com_bl: 0.048246, rms_heading_deg: 13.6297, objective: 0.0589164}
      MuJoCo ellipsoid model, default coefficients: {rms_com_bl: 0.209641, rms_heading_deg: 46.2547, objective: 0.695678}
      calibrated: {rms_com_bl: 0.0379339, rms_heading_deg: 2.36758, objective: 0.00314649}
    held_out:
      MuJoCo inertia model (the env's default): {rms_com_bl: 0.0296298, rms_heading_deg: 10.2413, objective: 0.0328273}
      MuJoCo ellipsoid model, default coefficients: {rms_com_bl: 0.111445, rms_heading_deg: 37.7076, objective: 0.445544}
      calibrated: {rms_com_bl: 0.0308972, rms_heading_deg: 3.59194, objective: 0.00488481}
  versions: {mujoco: 4.1.0, numpy: 2.4.6, scipy: 1.17.1}
