# flexlab: one run = plant + scenario + observer + controller + reference + simulation.
# Compose and inspect with:  python -m flexlab --cfg job
defaults:
  - flexlab_schema
  - plant: paper
  - scenario: nominal       # what a real rig adds: noise, disturbance, saturation, mismatch, sampled (conf/scenario/)
  - observer: luenberger
  - controller: nn_dsc
  - reference: sine
  - sim: default
  - override hydra/launcher: local    # multirun: local processes (joblib), complete jobs not started; ray / slurm: see conf/hydra/launcher/
  - override hydra/sweeper: planned   # Hydra's basic sweeper, each job composed once (hydra_plugins/flexlab_launch)
  - _self_

hydra:
  # <pid>-<4 hex digits> (flexlab.runs.runguard): runs started in the same second never share a folder.
  # A run's name: run.name, then the options the command line chose (controller=eso: paper_eso;
  # flexlab.runs.naming).  A sweep's folder keeps run.name: each job resolves it again with its own options.
  run:
    dir: experiments/runs/${now:%Y-%m-%d_%H-%M-%S}_${flexlab.name:${run.name},${hydra.overrides.task}}_${flexlab.unique:}
  sweep:
    dir: experiments/sweeps/${now:%Y-%m-%d_%H-%M-%S}_${run.name}_${flexlab.unique:}
    subdir: ${hydra.job.num}
  job:
    name: flexlab
    chdir: false
  callbacks:
    # Every multirun: all jobs validated before any starts; afterwards summary.{parquet,csv},
    # report.md and figures/ in the sweep folder.
    sweep_report:
      _target_: flexlab.jobs.sweep.callback.SweepReportCallback
      primary_metric: max_abs_s1_final
      maximize: false     # true when larger is better (e.g. fraction_bounded of Monte Carlo jobs)
      budget: null        # [N m] max |u|: only jobs within it are ranked best; null: ordered at unequal effort
      publish_dir: null   # the sweep's publish folder (ablations: reports/ablations/<name>); used with run.publish=true
      validate_first: true   # compose and validate every job before any starts
    # Every run and sweep: a writable folder held by one process, checked before anything is written.
    run_guard:
      _target_: flexlab.runs.runguard.RunGuard
    # Every sweep job, when it ends: "flexlab: sweep progress: k/N done (...)", with the time left.
    sweep_progress:
      _target_: flexlab.jobs.sweep.progress.SweepProgress
