# MuJoCo fluid config fitted to LBM rollouts by python -m transfer.calibrate (docs/calibration.md).
# Use: --fluid-config FILE, or gymnasium.make('FishFastStart-v0', fluid_config=FILE).
format: fishstart-fluid/1
fluid: {model: ellipsoid, density: 1000.0, viscosity: 0.001}
groups:
  head:
    fluidcoef: [0.4967182178385938, 0.8504027614846463, 0.0008964452290844656, 6.548575951585747, 3.6859697438559054]
    added_inertia: 3.082529495470408
  body:
    fluidcoef: [0.793287281615631, 4.647207342874864e-05, 0.0019444143927380062, 0.0006359431605424214, 3.5243028381268684]
    added_inertia: 0.6645096657468383
  tail:
    fluidcoef: [1.7623028112324672, 5.414719168113435e-08, 5.099046509053638e-05, 2.820401294648652, 9.999999989317093]
    added_inertia: 0.9080545896619664
randomize: {fluid: 0.3, added_inertia: 0.5, kp: 0.2, kd: 0.2, latency_probability: 0.2}
provenance:
  created_by: python -m transfer.calibrate --out runs/calibrate/refined_policy_it120 --policy docs/results/pretrain_fast_plain_s0/model.zip
    --policy docs/results/pretrain_fast_calib_rand_s0/model.zip --max-iterations 120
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
      max_lattice_speed: null
      ib_iterations: 3
      kernel: roma3
      retraction: 0.0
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
    - {name: policy0_30deg, kind: policy, escape_direction_deg: 30.0, heading_deg: 0.0, steps: 50, policy: docs/results/pretrain_fast_plain_s0/model.zip}
    - {name: policy0_150deg, kind: policy, escape_direction_deg: 150.0, heading_deg: 0.0, steps: 50, policy: docs/results/pretrain_fast_plain_s0/model.zip}
    - {name: policy1_90deg, kind: policy, escape_direction_deg: 90.0, heading_deg: 0.0, steps: 50, policy: docs/results/pretrain_fast_calib_rand_s0/model.zip}
    held_out:
    - {name: baseline_90deg, kind: baseline, escape_direction_deg: 90.0, heading_deg: 0.0, steps: 50}
    - {name: random_s0_1, kind: random, escape_direction_deg: 0.0, heading_deg: 0.0, steps: 50, seed: 1, hold_steps: 5}
    - {name: random_s0_3, kind: random, escape_direction_deg: 0.0, heading_deg: 0.0, steps: 50, seed: 3, hold_steps: 5}
    - {name: policy0_90deg, kind: policy, escape_direction_deg: 90.0, heading_deg: 0.0, steps: 50, policy: docs/results/pretrain_fast_plain_s0/model.zip}
    - {name: policy1_30deg, kind: policy, escape_direction_deg: 30.0, heading_deg: 0.0, steps: 50, policy: docs/results/pretrain_fast_calib_rand_s0/model.zip}
    - {name: policy1_150deg, kind: policy, escape_direction_deg: 150.0, heading_deg: 0.0, steps: 50, policy: docs/results/pretrain_fast_calib_rand_s0/model.zip}
  objective: mean over every sample of (|X_mujoco - X_lbm| / 0.32 m)^2 + wrap(psi_mujoco - psi_lbm)^2 (X centre
    of mass, psi heading in rad), recorded actions replayed open loop
  optimizer:
    method: scipy.optimize.least_squares (trf, 2-point, bounds)
    diff_step: 0.001
    max_nfev: 120
    nfev: 66
    njev: 57
    status: 3
    message: '`xtol` termination condition is satisfied.'
    diverged_replays: 0
    bounds:
      fluidcoef: [0.0, 10.0]
      added_inertia: [0.0, 4.0]
    objective_start: 1.1905259967077324
    objective_end: 0.006243829511510373
  errors:
    fit:
      MuJoCo inertia model (the env's default): {rms_com_bl: 0.0610284, rms_heading_deg: 17.4548, objective: 0.0965318}
      MuJoCo ellipsoid model, default coefficients: {rms_com_bl: 0.221534, rms_heading_deg: 61.214, objective: 1.19053}
      calibrated: {rms_com_bl: 0.0542775, rms_heading_deg: 3.29029, objective: 0.00624383}
    held_out:
      MuJoCo inertia model (the env's default): {rms_com_bl: 0.0681676, rms_heading_deg: 11.7953, objective: 0.0470281}
      MuJoCo ellipsoid model, default coefficients: {rms_com_bl: 0.125342, rms_heading_deg: 52.8268, objective: 0.865796}
      calibrated: {rms_com_bl: 0.0512509, rms_heading_deg: 9.72136, objective: 0.0314144}
  versions: {mujoco: 4.1.0, numpy: 2.4.6, scipy: 1.17.1}
