# @package _global_
# Ablation: what the networks approximate and the RBF form, both [choice]s
# (docs/model.md §3): nn_target full | residual, denominator 2b^2 | b^2, and the
# span of the 7 diagonal centres (conf/controller/nn_dsc_diagonal.yaml; the paper's
# [-3, 3], half and double it).
#   python -m flexlab -m +experiment=ablate_nn
defaults:
  - paper
  - override /controller: nn_dsc_diagonal
  - _self_

run:
  name: ablate_nn
  publish_dir: null
  figures: false   # per-job figures: add run.figures=true (about 1.3 s per job)

hydra:
  sweeper:
    params:
      controller.nn_target: full,residual
      controller.rbf.denominator: 2b2,b2
      controller.rbf.span: "[-1.5,1.5],[-3.0,3.0],[-6.0,6.0]"
  callbacks:
    sweep_report:
      publish_dir: reports/ablations/nn
