# @package _global_
# The controllers on the two-link arm (conf/plant/twolink.yaml), as +experiment=baselines does on the
# paper's plant: the paper's NN-DSC per joint (the claims speak about it), NN-DSC adjusted for the arm,
# full-state and observer-fed backstepping, and the ESO with bandwidths for the arm; P6-P8, and the
# mismatch grid on both joints' stiffness k and both links' masses m (true = nominal * (1 + m)).
defaults:
  - override /plant: twolink
  - override /observer: luenberger_twolink
  - override /reference: sine_twolink

run:
  name: baselines_twolink

comparison:
  publish_dir: reports/baselines_twolink
  tracking_tolerance: 0.05
  mismatch: [-0.4, -0.2, -0.1, 0.1, 0.2, 0.4]
  mismatch_params: [k, m]
  variants:
    - label: nn_dsc
      overrides: [controller=nn_dsc]
    - label: nn_dsc_residual
      overrides: [controller=nn_dsc_twolink]
    - label: backstepping_state
      overrides: [controller=backstepping, controller.feedback=state]
    - label: eso
      overrides: [controller=eso_twolink]
    - label: backstepping_observer
      overrides: [controller=backstepping, controller.feedback=observer]
