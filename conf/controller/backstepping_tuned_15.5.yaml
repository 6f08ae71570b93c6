# State-feedback backstepping on the paper plant tuned for max|u| <= 15.5 N m.
# From the study +experiment=fair_comparison (reports/fair_comparison, case "paper", budget max|u| <= 15.5:
# 40 trials of Optuna TPE, seed 0, sim.integrator=bdf rtol 1e-7), the best admissible trial, every digit of
# its gains/paper_budget_15.5.yaml (recomputed at commit c524ca5, equal to the gains the committed
# reports/scenarios used). Committed so +experiment=scenarios runs from the repository alone.
defaults:
  - backstepping
  - _self_
tuned_for: paper
feedback: state
k1: 0.13302148646576467
k2: 4.538570118383618
k3: 0.1987619526979082
k4: 0.18340299665115598
