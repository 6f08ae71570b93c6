# An observer gain for the Quanser rotary flexible joint (plant=quanser_rotflex): poles of the linearised
# error dynamics A_p - L C at -60, -70, -80, -90 (cos x1 = 1; at cos x1 = -1 they move to -109, -71 ± 24j,
# -50), placed on the plant's Jacobian.
defaults:
  - luenberger
  - _self_
tuned_for: quanser_rotflex
L: [300.0, 32386.0, 4072.0, 19488.0]
xhat0: [0.0, 0.1, 0.1, 0.1]
