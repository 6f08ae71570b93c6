# NN-DSC on the paper plant tuned for max|u| <= 15.5 N m (the paper NN-DSC's own peak).
# From the study +experiment=fair_comparison (reports/fair_comparison, case "paper", budget max|u| <= 15.5:
# 3 seeds x 40 trials of Optuna TPE from seed 0, sim.integrator=bdf
# rtol 1e-7), the best admissible trial, every digit of
# its gains/paper_budget_15.5.yaml (regenerated at commit f7ed23d, the gains
# the committed reports/scenarios uses). Committed so +experiment=scenarios runs from the repository alone.
defaults:
  - nn_dsc
  - _self_
tuned_for: paper
c1: 10.023087834171447
c2: 1.8470550520076767
c3: 2.0799616697038386
c4: 3.8449804240303225
tau3: 2.1103514087719133
tau4: 2.6844046830952433
