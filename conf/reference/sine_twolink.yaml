# yr_i = a_i sin(w_i t) per joint, for the two-link arm (plant=twolink): a = (1.0, 0.5) rad, w = (1.0, 1.5) rad/s
# (a [choice] of docs/model.md §8: both joints move, at unrelated frequencies).
defaults:
  - sine
  - _self_
amplitude: [1.0, 0.5]
omega: [1.0, 1.5]
