# SM-ADRC gains tuned in simulation by crawler_tune (crawler_sm_adrc): NOT the paper's values.
# algorithm: spso; seed: 1; particles: 50; iterations: 120 (stopped: iterations); evaluations: 6000
# best fitness: 5.385985227022136
# fitness: J = ITAE(position error) + 0.1 m/rad * ITAE(heading error) + 0.0002 * (TV(u_v) + TV(u_w)), true pose, horizon 18.37 s, mean over terrain seeds [1, 2]; off the path: 1.69e+04 * (2 - t/T)
# path: u; presets: plant 'default', terrain 'grass', sensors 'default'
# tuned: linear.k1, linear.k2, linear.k3, linear.b0, linear.beta1, linear.beta2, linear.beta3, angular.k1, angular.k2, angular.k3, angular.b0, angular.beta1, angular.beta2, angular.beta3
# bounds: config/tuning/bounds.yaml; start and untuned fields: config/gains/u_sma.yaml
# best of 3 SPSO runs (seeds [1, 2, 3]) of crawler_compare; held-out terrain seeds 101..110 (table: u_table.md of its output, docs/tuning.md)
# source: git e21fedc
# date: 2026-12-12T10:47:16+00:00
# command: crawler_compare
# Format: ROS parameters (--params-file, ros2 param load, controller_node/reload_gains).
/**/controller_node:
  ros__parameters:
    linear:
      k1: 236.8737731640285
      k2: 176.62778283557978
      k3: 77.53782832974906
      b0: 10.533028670734138
      beta1: 361.20428596640414
      beta2: 511.09302771215886
      beta3: 3255.2004930652984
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
      k1: 400.0
      k2: 400.0
      k3: 164.12365712649202
      b0: 24.487606452678655
      beta1: 195.8939705117299
      beta2: 200.0
      beta3: 2575.512171622928
      c_s: 0.5
      gamma: 0.5
      alpha1: 0.5
      alpha2: 0.25
      delta: 0.1
      a3: 0.75
      a4: 1.25
      a5: 1.5
      eps0: 1.0
