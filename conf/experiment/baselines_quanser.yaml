# @package _global_
# The three controllers on the Quanser rotary-flexible-joint preset (conf/plant/quanser_rotflex.yaml),
# each with an option tuned for it (the paper's gains are for K/I = 40; here K/I = 352, K/J = 721):
# conf/controller/nn_dsc_quanser.yaml, eso_quanser.yaml, conf/observer/luenberger_quanser.yaml.
defaults:
  - override /plant: quanser_rotflex
  - override /observer: luenberger_quanser
  - override /reference: sine_small   # 0.5 sin t

run:
  name: baselines_quanser

sim:
  # The ESO's lumped state ẑ5 is ~ (K/I)(K/J) q1 ~ 1e5 here: a physical value, not divergence.
  divergence_bound: 1.0e8

claims:
  signal_bounds:
    lumped: 1.0e7         # the ESO's ẑ5, as above

comparison:
  publish_dir: reports/baselines_quanser
  tracking_tolerance: 0.05
  mismatch: [-0.4, -0.2, -0.1, 0.1, 0.2, 0.4]
  mismatch_params: [K, MgL]
  variants:
    - label: nn_dsc
      overrides: [controller=nn_dsc_quanser]
    - label: backstepping_state
      overrides: [controller=backstepping, controller.feedback=state]
    - label: eso
      overrides: [controller=eso_quanser]
    - label: backstepping_observer
      overrides: [controller=backstepping, controller.feedback=observer]
