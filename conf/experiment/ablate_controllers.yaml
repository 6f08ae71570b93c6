# @package _global_
# Ablation: the three controllers of the comparison (docs/model.md §3, §5, §6) on the
# paper's plant and reference, against a stiffness mismatch: the plant's true K
# varies while observer and controllers keep the nominal K = 40. Each controller
# runs with its option's values (NN-DSC: the paper's; backstepping k1..k4 = 4,
# state feedback; ESO omega0 = 40, omegac = 6).
#   python -m flexlab -m +experiment=ablate_controllers
defaults:
  - paper
  - _self_

run:
  name: ablate_controllers
  publish_dir: null
  figures: false

plant:
  nominal:
    K: 40.0

hydra:
  sweeper:
    params:
      controller: nn_dsc,backstepping,eso
      plant.K: 34.0,40.0,46.0
  callbacks:
    sweep_report:
      publish_dir: reports/ablations/controllers
