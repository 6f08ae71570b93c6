# The digital implementation of scenario=sampled at 1000 Hz (4096-count encoder, no computation delay).
defaults:
  - sampled
  - _self_
name: sampled_1khz
rate_hz: 1000.0
