"""A Ray cluster of one node for the tests: ``ray start --head`` on loopback, stopped by its own process id.

Ray's ``ray start`` and ``ray.init(address=...)`` turn 127.0.0.1 into the machine's network address
unless multi-machine clusters are switched off (:data:`LOOPBACK`, set for the head and for the
drivers that connect to it), so the test cluster listens, and is reached, on loopback alone.  Its ports are free ones picked here, and its
files live in a folder of its own: nothing is shared with another Ray on the machine (``ray stop``
would end every Ray of the machine, so it is not used).
"""

from __future__ import annotations

import atexit
import contextlib
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Iterator

STARTED = "Ray runtime started"


def _token_file() -> str:
    """A private file holding a fresh token: Ray 2.59 and later start a head with token authentication on,
    and every driver that connects must present the same token (older Rays ignore both variables)."""
    handle, path = tempfile.mkstemp(prefix="flexlab-ray-token-")  # 0600
    with os.fdopen(handle, "w") as out:
        out.write(secrets.token_hex(32))
    atexit.register(os.unlink, path)
    return path


# Ray keeps 127.0.0.1 as the node's address instead of the machine's: for the head, and for every driver
# that connects to it (a driver would otherwise look for the head at the machine's address); and the
# test cluster's own token, for the head and its drivers.
LOOPBACK = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN_PATH": _token_file()}
START_TIMEOUT_S = 180


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@contextlib.contextmanager
def ray_head(cpus: int = 2) -> Iterator[str]:
    """A running head node with ``cpus`` CPUs; its address, 127.0.0.1:PORT."""
    ray = Path(sys.executable).with_name("ray")
    # A short folder: Ray's socket paths under it must stay below the 107 characters of a Unix socket.
    folder = Path(tempfile.mkdtemp(prefix="rayhead", dir="/tmp"))
    address = f"127.0.0.1:{free_port()}"
    log = folder / "head.log"
    env = {**os.environ, **LOOPBACK, "RAY_USAGE_STATS_ENABLED": "0"}
    cmd = [str(ray), "start", "--head", "--block", f"--port={address.rsplit(':', 1)[1]}", f"--num-cpus={cpus}",
           "--node-ip-address=127.0.0.1", "--include-dashboard=false", "--disable-usage-stats",
           f"--dashboard-agent-listen-port={free_port()}", f"--temp-dir={folder / 't'}"]
    with open(log, "w") as out:
        # Its workers start in its folder (not the tests'), and its own process group holds every Ray process.
        head = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                                cwd=folder, start_new_session=True)
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while STARTED not in log.read_text():
            if head.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"ray start --head did not start ({head.returncode}):\n{log.read_text()[-3000:]}")
            time.sleep(0.5)
        yield address
    finally:
        head.send_signal(signal.SIGTERM)  # ray start stops the processes it started
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            pass
        with contextlib.suppress(ProcessLookupError):
            os.killpg(head.pid, signal.SIGKILL)  # whatever of its group is left
        shutil.rmtree(folder, ignore_errors=True)
