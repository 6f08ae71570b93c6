# @package _global_
# Tune the chosen controller's gains: minimise the final-window max|s1| subject to max|u| <= tune.budget,
# over the search space its option declares (`search:` in conf/controller/<option>.yaml), with Optuna's
# TPE sampler.  Any plant, reference and scenario compose with it:
#   python -m flexlab +experiment=tune controller=eso tune.budget=30
#   python -m flexlab +experiment=tune controller=nn_dsc_quanser plant=quanser_rotflex observer=luenberger_quanser reference=sine_small
# Writes trials.{parquet,csv}, conf/controller/tuned_<name>.yaml, report.md and figures/tradeoff.png into
# the job folder; study.db makes it resumable (rerun with the same hydra.run.dir).
# Gains are runtime parameters, so one compiled library serves every trial: the fast compiled BDF
# driver at rtol 1e-7 (on the paper loop NN-DSC's final-window max|s1| is within 1e-5 relative of CVODES at
# rtol 1e-9, the ESO's within 4e-7; errors near 1e-6 rad, as observer-fed backstepping's, within 4e-4).
defaults:
  - paper
  - _self_

run:
  name: tune
  publish_dir: null
  figures: false

sim:
  integrator: bdf
  rtol: 1.0e-7
  atol: 1.0e-9
  max_num_steps: 1000     # per 1-s chunk (20000 over the 20 s): a trial the solver struggles with ends in a second

tune:
  budget: 15.5      # [N m] max|u|: the paper NN-DSC's own peak (15.06 N m on the paper plant), so its gains are feasible
  trials: 30
  seed: 0
  seeds: 3          # the search repeated with seeds seed, seed+1, ...: the report gives the spread of the best
  startup_trials: 10
  converged_tol: 0.05  # best improved by more than 5 % over the last quarter of trials: "not converged"
  refine_trials: 0     # CMA-ES trials after the TPE ones, from each seed's best admissible trial
