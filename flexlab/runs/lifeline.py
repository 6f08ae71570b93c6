"""Child processes die with their parent, so a killed run leaves no worker behind.

On Linux the kernel sends the child SIGKILL when its parent ends
(``prctl(PR_SET_PDEATHSIG)``); elsewhere a daemon thread polls the parent pid.
Used by the forked figure process of a run and the worker processes of a Monte
Carlo job.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time

PR_SET_PDEATHSIG = 1
POLL_S = 0.5
_bound_to: int | None = None


def die_with(parent_pid: int) -> None:
    """End this process when ``parent_pid`` (its parent) ends; at once if it already has."""
    global _bound_to
    if _bound_to == parent_pid:
        return
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    else:
        threading.Thread(target=_watch, args=(parent_pid,), daemon=True, name="lifeline").start()
    _bound_to = parent_pid
    if os.getppid() != parent_pid:  # the parent ended before the signal was armed
        os._exit(1)


def _watch(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(POLL_S)
    os._exit(1)
