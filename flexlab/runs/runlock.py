"""One writer per folder: an exclusive ``flock`` on ``<folder>/.flexlab.lock``.

The kernel drops the lock when the process holding it ends, however it ends
(SIGKILL included), so a lock never outlives a killed run and never needs
clearing by hand.  The lock file holds the holder's pid, for messages.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

LOCK_NAME = ".flexlab.lock"


class FolderBusy(Exception):
    """Another process holds the folder's lock."""

    def __init__(self, folder: Path, pid: int | None):
        self.folder, self.pid = Path(folder), pid
        holder = f" (pid {pid})" if pid else ""
        super().__init__(f"{self.folder} is being written by another process{holder}")


class FolderLock:
    """``with FolderLock(folder):`` holds the folder's lock, or raises :class:`FolderBusy` at once
    (``with FolderLock(folder).acquire(wait=True):`` waits for it instead)."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self._file = None

    @property
    def path(self) -> Path:
        """The lock file in the folder."""
        return self.folder / LOCK_NAME

    def acquire(self, wait: bool = False) -> "FolderLock":
        """Take the lock (creating the folder); ``wait``: block until the holder lets go."""
        self.folder.mkdir(parents=True, exist_ok=True)
        file = open(self.path, "a+", encoding="utf-8")  # noqa: SIM115 - held until release()
        try:
            fcntl.flock(file.fileno(), fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            file.close()
            raise FolderBusy(self.folder, holder(self.folder)) from None
        file.truncate(0)
        file.write(f"{os.getpid()}\n")
        file.flush()
        self._file = file
        return self

    def release(self) -> None:
        """Let go of the lock (nothing if it is not held)."""
        if self._file is not None:
            self._file.close()  # closing the descriptor drops the lock
            self._file = None

    def __enter__(self) -> "FolderLock":
        return self if self._file is not None else self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def holder(folder: Path) -> int | None:
    """The pid holding ``folder``'s lock, or None if nobody holds it."""
    path = Path(folder) / LOCK_NAME
    try:
        file = open(path, encoding="utf-8")  # noqa: SIM115
    except OSError:
        return None
    with file:
        try:
            fcntl.flock(file.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            text = file.read().strip()
            return int(text) if text.isdigit() else -1
        return None
