# Integration and output grid: horizon T, grid dt, integrator and tolerances, divergence bound (SimConfig).
defaults:
  - sim_schema
  - _self_
