# NN-DSC per joint, adjusted for the two-link arm (plant=twolink): nn_target residual (the nominal coupled
# model is compensated, the networks learn the mismatch) and fast DSC filters tau3 = tau4 = 0.01 (with the
# paper's slow tau3 = 3, tau4 = 2 the residual loop diverges at 2 s); the paper's other values per joint.
defaults:
  - nn_dsc
  - _self_
tuned_for: twolink
nn_target: residual
tau3: 0.01
tau4: 0.01
search:  # around these fast filters (the paper option's box is for its slow tau3 = 3, tau4 = 2)
  c1: {low: 1.0, high: 20.0, log: true}
  c2: {low: 1.0, high: 20.0, log: true}
  c3: {low: 1.0, high: 20.0, log: true}
  c4: {low: 1.0, high: 20.0, log: true}
  tau3: {low: 0.002, high: 0.1, log: true}
  tau4: {low: 0.002, high: 0.1, log: true}
