# Baseline C-start parameters written by python -m evaluation.calibrate_baseline (rerun, do not edit)
params:
  bend_amp:
  - 0.7760508338907053
  - 0.9452757201329066
  bend_shape:
  - 0.9570582448957294
  - 0.2561856816290744
  switch_lead:
  - 0.04799545738484784
  - 0.11845803723932175
  stage1_max_s: 0.5913522119796923
  flip_amp: 0.7897118777208071
  flip_shape: 0.4975556065276774
  flip_s: 0.1469975778877643
  hold_gain: 4.917145797585855
  hold_max: 0.9689405527465484
calibration:
  date: '2026-12-13T04:46:28+00:00'
  command: python -m models.calibrate_baseline --no-turn-penalty 60 --out runs/calib/baseline3.yaml
    --record runs/calib/baseline3_calibration.md
  sim: mujoco
  fluid_model: inertia
  directions_deg:
  - 15.0
  - 30.0
  - 45.0
  - 60.0
  - 75.0
  - 90.0
  - 105.0
  - 120.0
  - 135.0
  - 150.0
  - 165.0
  trials: 2
  seed: 1
  optimizer: differential_evolution(maxiter=20, popsize=8, seed=1), 2016 evaluations
  no_turn_penalty_deg: 60.0
  displacement_credit_deg_per_bl: 20.0
  objective_deg: 19.3732147620547
  mean_direction_error_deg: 11.981854442441845
  worst_direction_error_deg: 21.31002101187235
  worst_direction_deg: 15.0
  direction_error_deg:
    '15': 21.31002101187235
    '30': 18.02331730992706
    '45': 14.962489143118667
    '60': 12.058147312635032
    '75': 13.490628338116476
    '90': 6.4069193802298265
    '105': 3.6794920214305753
    '120': 5.386705070635884
    '135': 5.669273293579702
    '150': 12.35064758646287
    '165': 18.462758398851843
