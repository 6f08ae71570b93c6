"""Helpers of the crash and concurrency tests: start flexlab paused at a named stage, watch processes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from flexlab.runs import testhook


def start_paused(args: list[str], cwd: Path, stage: str, announce: Path, **popen) -> subprocess.Popen:
    """``python -m flexlab ARGS`` that stops at ``stage`` (in its own session, so the test can kill it all)."""
    env = {**os.environ, testhook.STAGE: stage, testhook.ANNOUNCE: str(announce)}
    return subprocess.Popen([sys.executable, "-m", "flexlab", *args], cwd=cwd, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, **popen)


def wait_paused(proc: subprocess.Popen, announce: Path, timeout: float = 120) -> int:
    """Wait until a process announces it reached its stage; the pid that did."""
    deadline = time.monotonic() + timeout
    while not announce.exists():
        if proc.poll() is not None:
            raise AssertionError(f"ended before its stage (exit {proc.returncode}):\n{proc.stderr.read()[-3000:]}")
        assert time.monotonic() < deadline, "the stage was never reached"
        time.sleep(0.05)
    return int(announce.read_text())


def kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL a process started by :func:`start_paused` and everything in its session."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


def alive(pid: int) -> bool:
    """Is ``pid`` a running process (a zombie waiting to be reaped counts as dead)?"""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


def descendants(pid: int) -> set[int]:
    """Every process below ``pid`` (Linux /proc)."""
    found, stack = set(), [pid]
    while stack:
        p = stack.pop()
        try:
            tasks = os.listdir(f"/proc/{p}/task")
        except OSError:
            continue
        for task in tasks:
            try:
                children = [int(c) for c in Path(f"/proc/{p}/task/{task}/children").read_text().split()]
            except OSError:
                continue
            stack += [c for c in children if c not in found]
            found.update(children)
    return found


def wait_dead(pids: set[int], timeout: float = 10) -> set[int]:
    """Wait until none of ``pids`` runs; those still running after ``timeout``."""
    deadline = time.monotonic() + timeout
    while (left := {p for p in pids if alive(p)}) and time.monotonic() < deadline:
        time.sleep(0.05)
    return left
