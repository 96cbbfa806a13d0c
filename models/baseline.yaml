# placeholder: overwritten by models/calibrate_baseline.py
params:
  bend_amp: [0.6, 1.0]
