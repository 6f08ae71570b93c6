# @package _global_
# My PID (controller/my_pid.yaml) against flexlab's backstepping and ESO on the paper's plant, observer and reference.
defaults:
  - override /plant: paper
  - override /observer: luenberger
  - override /reference: sine

run:
  name: my_pid_vs_baselines

comparison:
  variants:
    - label: my_pid                 # the first variant is the one the comparison claims speak about
      overrides: [controller=my_pid]
    - label: backstepping_observer
      overrides: [controller=backstepping, controller.feedback=observer]
    - label: eso
      overrides: [controller=eso]
