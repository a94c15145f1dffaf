# SM-ADRC gains tuned in simulation by crawler_tune (crawler_sm_adrc): NOT the paper's values.
# algorithm: pso; seed: 1; particles: 50; iterations: 120 (stopped: iterations); evaluations: 6000
# best fitness: 3.2964671075263725
# fitness: J = ITAE(position error) + 0.1 m/rad * ITAE(heading error) + 0.0002 * (TV(u_v) + TV(u_w)), true pose, horizon 12.38 s, mean over terrain seeds [1, 2]; off the path: 1e+04 * (2 - t/T)
# path: v; presets: plant 'default', terrain 'grass', sensors 'default'
# tuned: linear.k1, linear.k2, linear.k3, linear.b0, linear.beta1, linear.beta2, linear.beta3, angular.k1, angular.k2, angular.k3, angular.b0, angular.beta1, angular.beta2, angular.beta3
# bounds: config/tuning/bounds.yaml; start and untuned fields: config/gains/v_sma.yaml
# best of 3 PSO runs (seeds [1, 2, 3]) of crawler_compare; held-out terrain seeds 101..110 (table: v_table.md of its output, docs/tuning.md)
# source: git e21fedc
# date: 2026-12-12T10:51:30+00:00
# command: crawler_compare
# Format: ROS parameters (--params-file, ros2 param load, controller_node/reload_gains).
/**/controller_node:
  ros__parameters:
    linear:
      k1: 400.0
      k2: 164.66343044894217
      k3: 2.136326221471805
      b0: 25.78321041534378
      beta1: 60.0
      beta2: 200.0019209585112
      beta3: 2117.633634962482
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
      k1: 182.1955126574655
      k2: 6.544014271859171
      k3: 119.00621902969273
      b0: 13.327729661624618
      beta1: 60.0
      beta2: 999.9720483194958
      beta3: 2123.032695970652
      c_s: 0.5
      gamma: 0.5
      alpha1: 0.5
      alpha2: 0.25
      delta: 0.1
      a3: 0.75
      a4: 1.25
      a5: 1.5
      eps0: 1.0
