# Hydra's basic sweeper (the same jobs in the same order) whose check of each batch composes the jobs once,
# the defaults shared, and hands their config hashes to the launcher (hydra_plugins/flexlab_launch).
#   hydra/sweeper=basic: Hydra's own, which composes every job again before launching it.
defaults:
  - basic
  - _self_
_target_: hydra_plugins.flexlab_launch.PlannedSweeper
