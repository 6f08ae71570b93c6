# The paper's NN-DSC with its RBF centres generated instead of listed: `rbf.nodes` points evenly on the
# diagonal c_j = [v_j, v_j] over `rbf.span` (7 over [-3, 3] are the paper's centres), initial weights
# `weight_init` (1: the paper's ones) — so the number and spread of the centres can be swept.
defaults:
  - nn_dsc
  - _self_
rbf:
  centres: null
  nodes: 7
  span: [-3.0, 3.0]
W0: null
theta0: null
weight_init: 1.0
