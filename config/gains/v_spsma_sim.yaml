# SM-ADRC gains tuned in simulation by crawler_tune (crawler_sm_adrc): NOT the paper's values.
# algorithm: spso; seed: 1; particles: 50; iterations: 120 (stopped: iterations); evaluations: 6000
# best fitness: 3.2970273293326793
# fitness: J = ITAE(position error) + 0.1 m/rad * ITAE(heading error) + 0.0002 * (TV(u_v) + TV(u_w)), true pose, horizon 12.38 s, mean over terrain seeds [1, 2]; off the path: 1e+04 * (2 - t/T)
# path: v; presets: plant 'default', terrain 'grass', sensors 'default'
# tuned: linear.k1, linear.k2, linear.k3, linear.b0, linear.beta1, linear.beta2, linear.beta3, angular.k1, angular.k2, angular.k3, angular.b0, angular.beta1, angular.beta2, angular.beta3
# bounds: config/tuning/bounds.yaml; start and untuned fields: config/gains/v_sma.yaml
# best of 3 SPSO runs (seeds [1, 2, 3]) of crawler_compare; held-out terrain seeds 101..110 (table: v_table.md of its output, docs/tuning.md)
# source: git e21fedc
# date: 2026-12-12T10:51:30+00:00
# command: crawler_compare
# Format: ROS parameters (--params-file, ros2 param load, controller_node/reload_gains).
/**/controller_node:
  ros__parameters:
    linear:
      k1: 400.0
      k2: 167.55964586419682
      k3: 1.0
      b0: 25.77735286789251
      beta1: 60.000401613257225
      beta2: 200.0845001265952
      beta3: 1500.0070489558552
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
      k1: 184.25944771086068
      k2: 1.0
      k3: 172.66559873949714
      b0: 13.436478253360074
      beta1: 60.0
      beta2: 1000.0
      beta3: 4841.4436383671755
      c_s: 0.5
      gamma: 0.5
      alpha1: 0.5
      alpha2: 0.25
      delta: 0.1
      a3: 0.75
      a4: 1.25
      a5: 1.5
      eps0: 1.0
