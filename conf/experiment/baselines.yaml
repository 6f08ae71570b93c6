# @package _global_
# NN-DSC against the two baselines the paper cites (docs/model.md §5–6), on the paper's plant,
# observer and reference, with the same metrics: one job, one report.  Each variant chooses its
# controller option (the values live in conf/controller/); the first is the one the claims speak about.
defaults:
  - override /plant: paper
  - override /observer: luenberger
  - override /reference: sine

run:
  name: baselines

comparison:
  publish_dir: reports/baselines   # relative to the directory flexlab is run from
  tracking_tolerance: 0.05         # [rad], final-window max |s1| (P8)
  mismatch: [-0.4, -0.2, -0.1, 0.1, 0.2, 0.4]
  mismatch_params: [K, MgL]
  variants:
    - label: nn_dsc                # the paper's scheme: the claims speak about the first variant
      overrides: [controller=nn_dsc]
    - label: backstepping_state    # k1..k4 = 4, true state
      overrides: [controller=backstepping, controller.feedback=state]
    - label: eso                   # omega0 = 40, omegac = 6
      overrides: [controller=eso]
    - label: backstepping_observer # fed the Luenberger estimate (output feedback, like NN-DSC)
      overrides: [controller=backstepping, controller.feedback=observer]
