"""One writer per folder: an exclusive ``flock`` on ``<folder>/.flexlab.lock``.

The kernel drops the lock when the process holding it ends, however it ends
(SIGKILL included), so a lock never outlives a killed run and never needs
clearing by hand.  The lock file holds the holder's pid, for messages, and is removed
when the holder lets go (a finished folder keeps no lock file): a process that
locked a file just removed sees that it is no longer the folder's and takes the new one.
The lock file is never opened through a link (:mod:`flexlab.runs.infolder`).
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

from flexlab.runs import infolder

LOCK_NAME = infolder.LOCK_NAME


class FolderBusy(Exception):
    """Another process holds the folder's lock."""

    def __init__(self, folder: Path, pid: int | None):
        self.folder, self.pid = Path(folder), pid
        holder = f" (pid {pid})" if pid else ""
        super().__init__(f"{self.folder} is being written by another process{holder}")


class FolderLock:
    """``with FolderLock(folder):`` holds the folder's lock, or raises :class:`FolderBusy` at once
    (``with FolderLock(folder).acquire(wait=True):`` waits for it instead).  ``lock_name``: another lock
    file in the folder (a publisher locks its target from beside it, as it replaces the target whole)."""

    def __init__(self, folder: Path, lock_name: str = LOCK_NAME):
        self.folder, self.lock_name = Path(folder), lock_name
        self._file: int | None = None

    @property
    def path(self) -> Path:
        """The lock file in the folder."""
        return self.folder / self.lock_name

    def acquire(self, wait: bool = False) -> "FolderLock":
        """Take the lock (creating the folder); ``wait``: block until the holder lets go."""
        self.folder.mkdir(parents=True, exist_ok=True)
        while True:
            fd = infolder.open_lock(self.path)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
            except BlockingIOError:
                os.close(fd)
                raise FolderBusy(self.folder, holder(self.folder, self.lock_name)) from None
            if _same_file(fd, self.path):
                break
            os.close(fd)  # the holder removed it as we waited: lock the folder's current lock file
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._file = fd
        return self

    def release(self) -> None:
        """Remove the lock file and let go of the lock (nothing if it is not held)."""
        if self._file is not None:
            if _same_file(self._file, self.path):
                infolder.remove(self.path)
            os.close(self._file)  # closing the descriptor drops the lock
            self._file = None

    def __enter__(self) -> "FolderLock":
        return self if self._file is not None else self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _same_file(fd: int, path: Path) -> bool:
    try:
        here, there = os.fstat(fd), os.lstat(path)
    except OSError:
        return False
    return (here.st_dev, here.st_ino) == (there.st_dev, there.st_ino)


def holder(folder: Path, lock_name: str = LOCK_NAME) -> int | None:
    """The pid holding ``folder``'s lock, or None if nobody holds it."""
    path = Path(folder) / lock_name
    try:
        file = os.fdopen(os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC), encoding="utf-8")
    except OSError:
        return None
    with file:
        try:
            fcntl.flock(file.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            text = file.read().strip()
            return int(text) if text.isdigit() else -1
        return None
