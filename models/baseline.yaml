# Baseline C-start parameters; written by models/calibrate_baseline.py, rerun it rather than edit.
params:
  bend_amp:
  - 0.6826731307763397
  - 0.5584274437889277
  bend_shape:
  - 1.8697076559523311
  - 0.24468871367357403
  switch_lead:
  - 0.6408513358426754
  - 0.8477271050578322
  stage1_max_s: 0.4739701131107947
  flip_amp: 0.7222414398447823
  flip_shape: 1.8169864596446947
  flip_s: 0.07526430128529105
  hold_gain: 3.0941428146605716
  hold_max: 0.9260389464559641
calibration:
  date: '2026-12-13T04:13:32+00:00'
  command: python -m models.calibrate_baseline --maxiter 20 --out runs/calib/baseline.yaml
    --record runs/calib/baseline_calibration.md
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
  objective_deg: 18.568870615465123
  mean_direction_error_deg: 10.150052198482802
  worst_direction_error_deg: 16.837636833964638
  worst_direction_deg: 165.0
  direction_error_deg:
    '15': 9.981214455638096
    '30': 14.303544094998912
    '45': 14.139620709006023
    '60': 7.672402195726205
    '75': 3.1113046008432867
    '90': 8.985231267682792
    '105': 10.315107298540852
    '120': 10.77431957943735
    '135': 5.340698791597912
    '150': 10.18949435587474
    '165': 16.837636833964638
