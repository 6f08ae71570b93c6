# NN-DSC on the paper plant tuned for max|u| <= 15.5 N m (the paper NN-DSC's own peak).
# From the study +experiment=fair_comparison (reports/fair_comparison, case "paper", budget max|u| <= 15.5:
# 40 trials of Optuna TPE, seed 0, sim.integrator=bdf rtol 1e-7), the best admissible trial, every digit of
# its gains/paper_budget_15.5.yaml (recomputed at commit c524ca5, equal to the gains the committed
# reports/scenarios used). Committed so +experiment=scenarios runs from the repository alone.
defaults:
  - nn_dsc
  - _self_
tuned_for: paper
c1: 12.477101973115031
c2: 2.087612726457734
c3: 1.5546654705784806
c4: 9.081995416405636
tau3: 4.103522072734085
tau4: 3.5861272060454974
