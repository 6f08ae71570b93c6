# @package _global_
# The comparison of +experiment=baselines (NN-DSC, backstepping on the state and on the observer, the ESO)
# in each scenario a real rig adds: measurement noise, a disturbance, a torque limit, model mismatch, and
# the digital implementation at 1 kHz, 500 Hz and 200 Hz (4096-count encoder).  Gains: NN-DSC, state-feedback
# backstepping and the ESO at those the fair comparison tuned for max|u| <= 15.5 (committed options
# conf/controller/*_tuned_15.5.yaml, each naming its study); observer-fed backstepping, for which that
# study found no gains within the budget, at its option's.  Another study's gains:
#   python -m flexlab +experiment=scenarios comparison.tuned_gains=<fair job>/gains/paper_budget_15.5.yaml
# Report: who wins where (report.md); each scenario's full comparison in scenarios/<name>/.
defaults:
  - baselines
  - _self_

run:
  name: scenarios

sim:
  integrator: bdf      # as the fair comparison tuned: the same numbers for the same gains
  rtol: 1.0e-7
  atol: 1.0e-9
  max_num_steps: 10000    # per 1-s chunk, 200000 over the 20 s: the noise's kinks every 0.01 s need more than 1000

comparison:
  publish_dir: reports/scenarios
  variants:
    - label: nn_dsc
      overrides: [controller=nn_dsc_tuned_15.5]
    - label: backstepping_state
      overrides: [controller=backstepping_tuned_15.5]
    - label: eso
      overrides: [controller=eso_tuned_15.5]
    - label: backstepping_observer
      overrides: [controller=backstepping, controller.feedback=observer]
  mismatch: [-0.2, 0.2]     # a smaller robustness grid per scenario (P8)
  scenarios: [nominal, noise, disturbance, saturation, mismatch, sampled_1khz, sampled_500hz, sampled_200hz]
  tuned_gains: null
  budget: null         # the budget the tuned gains were tuned to (ranks only variants at equal effort)
