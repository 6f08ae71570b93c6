# A Luenberger observer for the two-link arm (plant=twolink): each joint's gain placed on its block of the
# linearised error dynamics A0 + dF/dX(0) at -16, -17, -18, -19 (the paper's L leaves every block's A
# unstable and the arm's loops diverge with it), started at the arm's known rest state x(0) = 0 so that a
# comparison of controllers is not one of observer start-up transients.
defaults:
  - luenberger
  - _self_
tuned_for: twolink
gain: placed
poles: [-16.0, -17.0, -18.0, -19.0]
xhat0: [0.0, 0.0, 0.0, 0.0]
