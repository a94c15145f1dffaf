# Gains of the PAPER (Yang et al., Sensors 2025, 25, 2113), Table 3, U path, SPSMA: after the improved PSO (SPSO).
# They were tuned for THE AUTHORS' robot, not for this package's simulator or your robot: a starting
# point and a search range, not a target. Run crawler_tune for gains of your own.
# From the paper: k1, k2, k3, b0, beta1, beta2, beta3 (Table 3); alpha1 0.5 (printed '5'), alpha2 0.25,
# delta 0.1 (eq. 30-31); a3 0.75, a4 1.25, a5 1.5 (eq. 34).
# Not in the paper (this package's defaults, docs/smadrc.md): c_s 0.5, gamma 0.5, eps0 1.0.
# Table 3's angular k1 row is printed shifted under 'linear' in the paper's flattened text; it is
# read here as angular k1 = 120 / 177.5 / 262.9 (SMA / PSMA / SPSMA).
# Format: ROS parameters (--params-file, ros2 param load, controller_node/reload_gains).
/**/controller_node:
  ros__parameters:
    linear:
      k1: 263.7
      k2: 175.5
      k3: 109.8
      b0: 28.6
      beta1: 218.3
      beta2: 880.12
      beta3: 4800.0
      c_s: 0.5
      gamma: 0.5
      alpha1: 0.5
      alpha2: 0.25
      delta: 0.1
      a3: 0.75
      a4: 1.25
      a5: 1.5
      eps0: 1.0
    angular:
      k1: 262.9
      k2: 218.8
      k3: 123.1
      b0: 28.5
      beta1: 216.9
      beta2: 785.3
      beta3: 4935.2
      c_s: 0.5
      gamma: 0.5
      alpha1: 0.5
      alpha2: 0.25
      delta: 0.1
      a3: 0.75
      a4: 1.25
      a5: 1.5
      eps0: 1.0
