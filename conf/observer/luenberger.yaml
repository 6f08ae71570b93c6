# Luenberger observer in the plant's canonical form (docs/model.md §2), the paper's gain and start.
defaults:
  - luenberger_schema
  - _self_
L: [12.0, 40.0, -6.0, -32.0]
sign_convention: minus_L_in_A   # [choice] A carries -L in its first column, the observer adds +L y
xhat0: [0.0, 0.5, 0.5, 0.5]
# paper: use L above; placed: python-control place on A0 + dF/dX(0) at `poles` (L is then ignored)
gain: paper
poles: [-16.0, -17.0, -18.0, -19.0]
