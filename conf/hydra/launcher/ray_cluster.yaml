# Ray on an existing cluster, e.g. started with `ray start --head` on the head node: flexlab's Ray launcher.
#   python -m flexlab -m hydra/launcher=ray_cluster hydra.launcher.ray.init.address=HOST:6379 +experiment=ablate_tau
# ("auto" connects to the cluster this machine is part of.)  The workers must have flexlab installed in the
# same version; results are written by the workers to hydra.sweep.dir (made absolute), so that folder must be
# on a file system the workers and this machine share, at the same path.
_target_: hydra_plugins.flexlab_launch.ray_launcher.RayLauncher
ray:
  init:                       # keyword arguments of ray.init
    address: auto
  remote:                     # keyword arguments of ray.remote for every job's task
    num_cpus: 1
