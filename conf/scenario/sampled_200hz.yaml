# The digital implementation of scenario=sampled at 200 Hz (4096-count encoder, no computation delay).
defaults:
  - sampled
  - _self_
name: sampled_200hz
rate_hz: 200.0
