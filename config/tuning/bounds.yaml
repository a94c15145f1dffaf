# Search box of crawler_tune / crawler_compare: [low, high] per tuned gain, both SM-ADRC channels
# (14 gains). Gains not listed here are not tuned: they keep the start file's values.
#
# The paper's ranges (Yang et al. 2025, §4: upper [400, 400, 30, 200, 1000, 5000], lower
# [1, 1, 1/30, 60, 200, 1500] for k1, k2, b0, beta1, beta2, beta3), widened where needed:
# - k3: not given by the paper; [1, 250] contains its results (up to 236.07).
# - b0: paper [1/30, 30]; high raised to 60. In this simulator the angular plant gain is
#   b2 ~ 17 rad/s^2/V with one control period of delay: k/b0 much above ~6 chatters at the
#   Nyquist rate (the paper's tuned V gains do, ±48 V), so the box must reach the stable region.
# - beta1: paper [60, 200], but its own result is 218.3; high 400 = observer_substeps / dt
#   (4 / 0.01 s): the largest beta1 for which every particle's observer takes the same Euler
#   sub-steps (GainFitness refuses more).
# The pre-optimisation gains (Tables 3/5) and every tuned value of Tables 3/5 lie inside.
# Note: with the controller's default eso_order 2, k3 and beta3 have no effect (third-order
# ESO only); they are kept so the search is the paper's 14-dimensional one.
linear:
  k1: [1.0, 400.0]
  k2: [1.0, 400.0]
  k3: [1.0, 250.0]
  b0: [0.0333, 60.0]
  beta1: [60.0, 400.0]
  beta2: [200.0, 1000.0]
  beta3: [1500.0, 5000.0]
angular:
  k1: [1.0, 400.0]
  k2: [1.0, 400.0]
  k3: [1.0, 250.0]
  b0: [0.0333, 60.0]
  beta1: [60.0, 400.0]
  beta2: [200.0, 1000.0]
  beta3: [1500.0, 5000.0]
