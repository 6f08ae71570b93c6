# The digital implementation of scenario=sampled at 500 Hz (4096-count encoder, no computation delay).
defaults:
  - sampled
  - _self_
name: sampled_500hz
rate_hz: 500.0
