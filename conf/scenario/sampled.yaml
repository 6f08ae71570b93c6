# A digital implementation: the observer and the controller run at `rate_hz` on the sampled encoder
# reading (rounded to 2 pi / counts_per_rev; null = exact), u is held between samples (zero-order
# hold), and with `delay: true` u computed from sample k is applied from sample k+1 on.  The plant
# stays continuous and is integrated between samples by sim.integrator.  The estimator and controller
# states advance by one forward-Euler step per sample (docs/model.md §9).  rate_hz * sim.dt, or
# 1 / (rate_hz * sim.dt), must be a whole number (every output sample is a sample instant, or lies on the
# plant's integration between two).
defaults:
  - sampled_schema
  - _self_
name: sampled
rate_hz: 1000.0
counts_per_rev: 4096
delay: false
# Between samples the plant is integrated by this one-step method (null: sim.integrator): a multistep
# method (cvodes, bdf, adams) restarts at order 1 at every sample and its error piles up over
# rate_hz * T restarts.
segment_integrator: dopri5
