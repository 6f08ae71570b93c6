# @package _global_
# A fair comparison: NN-DSC, backstepping (state and observer feedback) and the ESO, each tuned
# for its own gains (the search space its option declares) under the same budget on max|u| and the same
# number of TPE trials, then compared with the metrics, P6-P8 of +experiment=baselines; P7 at equal
# effort is judged beside P7 at the options' gains.  Two budgets per plant: the paper NN-DSC's own peak
# (15.06 N m on the paper plant, 6.81 N m for nn_dsc_quanser on the Quanser preset), rounded up so its
# gains are feasible, and ten times that.  Report: report.md of the job folder (reports/fair_comparison/
# only with run.publish=true).  Larger budgets start from the smaller ones' best gains.  With sim.crosscheck
# the comparisons and each search's chosen trial are repeated at 100 x tighter tolerances (the accuracy floors).
# About 5-10 minutes on 2 cores; fair.trials and the budgets are values:
#   python -m flexlab +experiment=fair_comparison fair.trials=60
defaults:
  - paper
  - _self_

run:
  name: fair_comparison
  publish_dir: reports/fair_comparison
  figures: false

fair:
  trials: 40
  seed: 0
  seeds: 3              # each search repeated with seeds 0, 1, 2: the report gives the spread of the best
  startup_trials: 10
  converged_tol: 0.05   # a search whose best improved by more than 5 % over its last quarter: not converged
  refine_trials: 0      # tune.refine_trials: CMA-ES trials from each seed's best admissible trial
  # Every case's configs: the compiled BDF driver (one library per variant serves all its trials).
  overrides: [sim.integrator=bdf, sim.rtol=1e-7, sim.atol=1e-9, run.figures=false]
  cases:
    - label: paper
      experiment: baselines
      budgets: [15.5, 155.0]
    - label: quanser
      experiment: baselines_quanser
      budgets: [7.0, 70.0]
