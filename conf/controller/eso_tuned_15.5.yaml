# The ESO controller on the paper plant tuned for max|u| <= 15.5 N m.
# From the study +experiment=fair_comparison (reports/fair_comparison, case "paper", budget max|u| <= 15.5:
# 3 seeds x 40 trials of Optuna TPE from seed 0, sim.integrator=bdf
# rtol 1e-7), the best admissible trial, every digit of
# its gains/paper_budget_15.5.yaml (regenerated at commit f7ed23d, the gains
# the committed reports/scenarios uses). Committed so +experiment=scenarios runs from the repository alone.
defaults:
  - eso
  - _self_
tuned_for: paper
omega0: 254.16152939350528
omegac: 5.406761286587319
