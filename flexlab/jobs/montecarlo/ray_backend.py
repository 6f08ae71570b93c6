"""The Monte Carlo job's blocks as Ray tasks, on a local Ray instance or an existing cluster.

``montecarlo.backend: ray`` with ``montecarlo.ray_address``: ``null`` starts a local instance for the
job (loopback only, ``montecarlo.workers`` CPUs, every core when 0) and stops it afterwards;
``"auto"`` joins the cluster this machine is part of; ``"HOST:PORT"`` that cluster's head.  Every
task runs :func:`flexlab.jobs.montecarlo.runner.simulate_block` on one block, so the rows are the local
backend's, row by row.  On a cluster every node needs flexlab installed in the same version.

:meth:`RayCluster.connect` fails fast, with a :class:`~flexlab.config.validate.ConfigError` (one
line, exit status 2) before any simulation: Ray not installed (how to install it), or no Ray
cluster at the address (which address was tried).  The sweeps' Ray launcher
(:mod:`hydra_plugins.flexlab_launch.ray_launcher`) starts Ray through the same checks.
"""

from __future__ import annotations

import socket
from typing import Callable, Iterator, Sequence

from flexlab.registry.rules import ConfigError

INSTALL = "pip install 'flexlab[ray]'"
CONNECT_TIMEOUT_S = 5.0


def _reachable(address: str) -> str | None:
    """None if something accepts TCP connections at HOST:PORT, else why not (one phrase)."""
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        return "it is not 'auto' or HOST:PORT"
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as err:
        return f"nothing answers there ({err.strerror or type(err).__name__})"
    return None


def import_ray(key: str, value):
    """The ``ray`` module, or a ConfigError on ``key = value`` (what asked for Ray) saying how to install it."""
    try:
        import ray  # optional (flexlab[ray]) and slow to import: only a job on Ray needs it
    except ImportError:
        raise ConfigError(key, value, f"needs Ray, which is not installed: {INSTALL}") from None
    return ray


def check_address(key: str, address: str | None) -> None:
    """A ConfigError on ``key`` unless something answers at ``address`` (None: a local instance, and
    "auto" pass): within CONNECT_TIMEOUT_S, where Ray itself would retry for much longer."""
    if address not in (None, "auto") and (why := _reachable(address)) is not None:
        raise ConfigError(key, address, f"no Ray cluster could be reached: {why}")


def start(ray, key: str, address: str | None, **options) -> None:
    """``ray.init(address=address, **options)``, every failure a ConfigError on ``key`` (the address's key)."""
    check_address(key, address)
    try:
        ray.init(address=address, **options)
    except Exception as err:  # noqa: BLE001 - Ray raises ConnectionError, RuntimeError ... for the same cause
        where = "a local Ray instance could not be started" if address is None else "no Ray cluster could be reached"
        raise ConfigError(key, address,
                          f"{where}: {type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}") from None


class RayCluster:
    """A connection to Ray for one job; ``map`` runs a function on blocks as tasks, results in order."""

    def __init__(self, ray, cpus: int):
        self._ray, self.cpus = ray, cpus

    @classmethod
    def connect(cls, address: str | None, local_cpus: int | None, section: str = "montecarlo") -> "RayCluster":
        """Ray at ``address`` (None: a local instance of ``local_cpus`` CPUs), started or joined for this job
        (``section``: the config section whose ``backend`` and ``ray_address`` asked for it, in errors)."""
        ray = import_ray(f"{section}.backend", "ray")
        options = dict(include_dashboard=False, log_to_driver=False, configure_logging=False)
        if address is None:
            options.update(num_cpus=local_cpus, _node_ip_address="127.0.0.1")
        start(ray, f"{section}.ray_address", address, **options)
        return cls(ray, int(ray.cluster_resources().get("CPU", 1)))

    def workers(self, n_samples: int, threads: int) -> int:
        """How many tasks of ``threads`` CPUs each the cluster runs at once (at most one per sample)."""
        return max(1, min(self.cpus // threads, n_samples))

    def map(self, fn: Callable, cfg, blocks: Sequence, threads: int) -> Iterator:
        """``fn(cfg, block)`` for every block as a Ray task of ``threads`` CPUs; the results in block order."""
        ray = self._ray
        task = ray.remote(num_cpus=threads)(fn)
        shared = ray.put(cfg)
        refs = [task.remote(shared, block) for block in blocks]
        for ref in refs:
            yield ray.get(ref)

    def close(self) -> None:
        """Disconnect from the cluster (a local instance ends)."""
        self._ray.shutdown()
