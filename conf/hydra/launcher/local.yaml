# Hydra's joblib launcher (local loky processes, one per core; its options: n_jobs, batch_size, pre_dispatch ...)
# that does not start the jobs whose folder already holds a complete result for their config (a resume):
# they return at once in the submitting process (hydra_plugins/flexlab_launch).  hydra/launcher=joblib: Hydra's own.
defaults:
  - joblib
  - _self_
_target_: hydra_plugins.flexlab_launch.LocalLauncher
