# The loop as designed: exact measurement, no disturbance, no torque limit, continuous time (the default).
defaults:
  - nominal_schema
  - _self_
name: nominal
