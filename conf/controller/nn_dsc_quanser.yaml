# NN-DSC gains that track on the Quanser rotary flexible joint (plant=quanser_rotflex, K/I = 352, K/J = 721).
# nn_target residual: the nominal f2, f4 (|f2| ~ (K/I)|x1 - x3| ~ 100s) are compensated and the networks
# learn the mismatch; the paper's full-target networks cannot reach that size.  Faster gains and filters.
defaults:
  - nn_dsc
  - _self_
tuned_for: quanser_rotflex
nn_target: residual
c1: 10.0
c2: 10.0
c3: 10.0
c4: 10.0
tau2: 0.01
tau3: 0.01
tau4: 0.01
search:  # around these fast gains and filters (the paper option's box is for its slow tau3 = 3, tau4 = 2)
  c1: {low: 1.0, high: 50.0, log: true}
  c2: {low: 1.0, high: 50.0, log: true}
  c3: {low: 1.0, high: 50.0, log: true}
  c4: {low: 1.0, high: 50.0, log: true}
  tau3: {low: 0.002, high: 0.1, log: true}
  tau4: {low: 0.002, high: 0.1, log: true}
