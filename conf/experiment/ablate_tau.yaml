# @package _global_
# Ablation: the DSC filter time constants (the paper prints tau1..tau3 = 0.01, 3, 2,
# read here as tau2..tau4, docs/model.md §4). A 5 x 5 grid of tau3 x tau4 around the paper's
# (3, 2) at the paper's tau2 = 0.01; the report has a heatmap of max|s1| over the
# final window.
#   python -m flexlab -m +experiment=ablate_tau
defaults:
  - paper
  - _self_

run:
  name: ablate_tau
  publish_dir: null
  figures: false   # per-job figures: add run.figures=true (about 1.3 s per job)

hydra:
  sweeper:
    params:
      controller.tau3: 1.0,2.0,3.0,5.0,10.0
      controller.tau4: 0.5,1.0,2.0,3.0,5.0
  callbacks:
    sweep_report:
      publish_dir: reports/ablations/tau
