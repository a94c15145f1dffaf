# Gains of the PAPER (Yang et al., Sensors 2025, 25, 2113), Table 5, V path, PSMA: after classic PSO.
# They were tuned for THE AUTHORS' robot, not for this package's simulator or your robot: a starting
# point and a search range, not a target. Run crawler_tune for gains of your own.
# From the paper: k1, k2, k3, b0, beta1, beta2, beta3 (Table 5); alpha1 0.5 (printed '5'), alpha2 0.25,
# delta 0.1 (eq. 30-31); a3 0.75, a4 1.25, a5 1.5 (eq. 34).
# Not in the paper (this package's defaults, docs/smadrc.md): c_s 0.5, gamma 0.5, eps0 1.0.
# Format: ROS parameters (--params-file, ros2 param load, controller_node/reload_gains).
/**/controller_node:
  ros__parameters:
    linear:
      k1: 331.72
      k2: 323.52
      k3: 215.45
      b0: 24.08
      beta1: 115.13
      beta2: 660.19
      beta3: 3600.0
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
      k1: 231.44
      k2: 225.18
      k3: 125.41
      b0: 23.51
      beta1: 113.69
      beta2: 670.38
      beta3: 3600.0
      c_s: 0.5
      gamma: 0.5
      alpha1: 0.5
      alpha2: 0.25
      delta: 0.1
      a3: 0.75
      a4: 1.25
      a5: 1.5
      eps0: 1.0
