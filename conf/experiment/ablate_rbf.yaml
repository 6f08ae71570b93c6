# @package _global_
# Ablation: the RBF network's size and width. Centres are `rbf.nodes` points on
# the diagonal over `rbf.span` = [-3, 3] (conf/controller/nn_dsc_diagonal.yaml; 7 nodes:
# the paper's c_j = [j, j]), initial weights all ones (the paper's), so the 7 x 0.5
# cell is the paper run.
#   python -m flexlab -m +experiment=ablate_rbf
defaults:
  - paper
  - override /controller: nn_dsc_diagonal
  - _self_

run:
  name: ablate_rbf
  publish_dir: null
  figures: false   # per-job figures: add run.figures=true (about 1.3 s per job)

hydra:
  sweeper:
    params:
      controller.rbf.nodes: 3,5,7,9,11
      controller.rbf.width: 0.25,0.5,1.0,2.0
  callbacks:
    sweep_report:
      publish_dir: reports/ablations/rbf
