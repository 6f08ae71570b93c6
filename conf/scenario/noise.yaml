# Seeded measurement noise: observer and controllers see y_meas = y + n(t); the metrics use the true y.
# n(t): Gaussian samples of deviation `std` every `sample_s`, drawn once from `seed`, linearly interpolated
# (a fixed function of t, so the loop stays a deterministic ODE).  1e-3 rad is about 0.65 counts of a
# 4096-count encoder.
defaults:
  - noise_schema
  - _self_
name: noise
noise:
  std: 1.0e-3      # [rad]
  seed: 0
  sample_s: 0.01   # [s]
