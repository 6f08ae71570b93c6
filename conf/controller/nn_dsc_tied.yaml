# The paper's NN-DSC with its adaptation settings tied as printed: one r = 0.2 for gamma2, gamma4, eta2,
# eta4 and one sigma = 0.01 for sigma2, sigma4.  Setting controller.gamma2 (or sigma2) sets the whole group.
defaults:
  - nn_dsc
  - _self_
gamma4: ${.gamma2}
eta2: ${.gamma2}
eta4: ${.gamma2}
sigma4: ${.sigma2}
