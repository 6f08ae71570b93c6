# yr = 0.5 sin t: the paper's reference at half the amplitude (for plants with a smaller range of motion).
defaults:
  - sine
  - _self_
amplitude: 0.5
