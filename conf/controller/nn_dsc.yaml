# The paper's adaptive neural output-feedback DSC controller (docs/model.md §3) with its printed values (Sec. 5).
defaults:
  - nn_dsc_schema
  - _self_
name: nn_dsc
c1: 4.5
c2: 3.5
c3: 2.5
c4: 9.0
gamma2: 0.2      # printed r2 ([choice]: read as the adaptation gain of W and of eps2)
gamma4: 0.2      # printed r4
eta2: 0.2
eta4: 0.2
sigma2: 0.01
sigma4: 0.01
delta2: 0.3
delta4: 0.3      # not printed: taken equal to delta2
tau2: 0.01       # printed tau1 ([choice]: indices shifted by one onto the filters of alpha1..alpha3)
tau3: 3.0        # printed tau2
tau4: 2.0        # printed tau3
rbf:
  centres: [[-3.0, -3.0], [-2.0, -2.0], [-1.0, -1.0], [0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]
  width: 0.5
  denominator: 2b2   # [choice] exp(-|Z - c|^2 / (2 b^2)); b2: / b^2
W0: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
theta0: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
eps2_0: 0.01
eps4_0: 0.01
nn_target: full      # [choice] full: the networks stand in for f2, f4; residual: they learn the mismatch
# The gains +experiment=tune searches (log scale): the four surface gains and the two slow DSC filters.
# Around the printed values: with the full-target networks most of a wider box (c up to 50, tau3, tau4
# down to 0.005) diverges within a second (21 of 30 trials of a first search did).
search:
  c1: {low: 1.0, high: 20.0, log: true}
  c2: {low: 1.0, high: 20.0, log: true}
  c3: {low: 1.0, high: 20.0, log: true}
  c4: {low: 1.0, high: 20.0, log: true}
  tau3: {low: 0.3, high: 5.0, log: true}
  tau4: {low: 0.3, high: 5.0, log: true}
