# Ray on a local instance started for the sweep (loopback only): flexlab's Ray launcher, one Ray task per job.
#   python -m flexlab -m hydra/launcher=ray_local +experiment=ablate_tau
# Each job is one Ray task with one CPU; num_cpus bounds how many run at once.  Jobs whose folder already
# holds a complete result are not sent, and Ray is not started when none is left (hydra_plugins/flexlab_launch).
_target_: hydra_plugins.flexlab_launch.ray_launcher.RayLauncher
ray:
  init:                       # keyword arguments of ray.init
    address: null             # start a local instance
    num_cpus: null            # null: every core
    include_dashboard: false
    _node_ip_address: 127.0.0.1
    object_store_memory: 78643200  # Ray's minimum (75 MiB): a job's config and result are small; the default
                                   # (30 % of memory) may not fit a container's /dev/shm
  remote:                     # keyword arguments of ray.remote for every job's task
    num_cpus: 1
