# @package _global_
# Ablation: the adaptation gains and the sigma-modification. The paper prints one
# r = 0.2 for gamma2, gamma4, eta2, eta4 and one sigma = 0.01 for sigma2, sigma4;
# here they stay tied (the option conf/controller/nn_dsc_tied.yaml) and
# `controller.gamma2` / `controller.sigma2` sweep all of each group at once.
#   python -m flexlab -m +experiment=ablate_adaptation
defaults:
  - paper
  - override /controller: nn_dsc_tied
  - _self_

run:
  name: ablate_adaptation
  publish_dir: null
  figures: false   # per-job figures: add run.figures=true (about 1.3 s per job)

hydra:
  sweeper:
    params:
      controller.gamma2: 0.05,0.2,0.8,3.2
      controller.sigma2: 0.001,0.01,0.1,1.0
  callbacks:
    sweep_report:
      publish_dir: reports/ablations/adaptation
