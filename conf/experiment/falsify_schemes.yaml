# @package _global_
# The falsification report (reports/falsification): +experiment=falsify's searches (P3 and P4 on the Monte
# Carlo boxes r = 0.2 and 0.5, every sampler, 10 repetitions) on the paper's NN-DSC loop, and the same
# searches on the ESO loop and on backstepping with the Luenberger observer (falsify.loops): the report
# says which scheme's claim is falsified first.
#   python -m flexlab +experiment=falsify_schemes
defaults:
  - falsify
  - _self_

falsify:
  loops:
    eso: [controller=eso]
    backstepping_observer: [controller=backstepping, controller.feedback=observer]
