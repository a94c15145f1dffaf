# Gains of the PAPER (Yang et al., Sensors 2025, 25, 2113), Table 5, V path, SPSMA: after the improved PSO (SPSO).
# They were tuned for THE AUTHORS' robot, not for this package's simulator or your robot: a starting
# point and a search range, not a target. Run crawler_tune for gains of your own.
# From the paper: k1, k2, k3, b0, beta1, beta2, beta3 (Table 5); alpha1 0.5 (printed '5'), alpha2 0.25,
# delta 0.1 (eq. 30-31); a3 0.75, a4 1.25, a5 1.5 (eq. 34).
# Not in the paper (this package's defaults, docs/smadrc.md): c_s 0.5, gamma 0.5, eps0 1.0.
# Format: ROS parameters (--params-file, ros2 param load, controller_node/reload_gains).
/**/controller_node:
  ros__parameters:
    linear:
      k1: 343.45
      k2: 353.22
      k3: 236.07
      b0: 28.63
      beta1: 130.27
      beta2: 782.38
      beta3: 4000.0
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
      k1: 342.43
      k2: 335.36
      k3: 186.22
      b0: 26.53
      beta1: 128.15
      beta2: 783.29
      beta3: 4200.0
      c_s: 0.5
      gamma: 0.5
      alpha1: 0.5
      alpha2: 0.25
      delta: 0.1
      a3: 0.75
      a4: 1.25
      a5: 1.5
      eps0: 1.0
