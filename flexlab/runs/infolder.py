"""Writing, deleting and locking inside a folder, never through a symbolic link.

A run, sweep or publish folder is written only inside itself.  A link planted in it
(``RUN/figures -> /elsewhere``, ``RUN/.flexlab.lock -> FILE``, ``reports/x/figures -> DIR``)
would send a write, a truncation or a delete to wherever it points, so every writer of a
folder goes through this module: the final component of a path is never followed (a file is
renamed into place, a delete removes the name, a lock file is opened with ``O_NOFOLLOW``), and
no folder between the *folder* and the file may be a link or a ``..``.

The folder is the nearest ancestor holding a lock file (:data:`LOCK_NAME`,
:mod:`flexlab.runs.runlock`): every writer holds its folder's lock while it writes, the
forked figure process included (its parent holds it).  A lock file is never looked for
through a link.  A path with no such ancestor (a fresh folder of the caller's own) is
checked from the path's own folder down.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

LOCK_NAME = ".flexlab.lock"


class LinkRefused(OSError):
    """A write would go through a symbolic link (or ``..``) inside a folder; the message is one line."""

    def __init__(self, link: Path, folder: Path | None):
        try:
            points = f" (to {os.readlink(link)})"
        except OSError:
            points = ""
        inside = f" inside {folder}" if folder is not None else ""
        super().__init__(f"{link} is a symbolic link{points}{inside}: flexlab writes a folder's files only in "
                         "the folder itself, never through a link; remove the link")
        self.link, self.folder = Path(link), folder


def _is_link(path: Path) -> bool:
    try:
        return stat.S_ISLNK(os.lstat(path).st_mode)
    except OSError:
        return False


def folder_of(path: Path) -> Path | None:
    """The folder ``path`` is written in: its nearest ancestor with a lock file, not looked for through a link."""
    for parent in Path(os.path.abspath(path)).parents:
        if _is_link(parent):
            continue
        try:
            if stat.S_ISREG(os.lstat(parent / LOCK_NAME).st_mode):
                return parent
        except OSError:
            pass
    return None


def check(path: Path, itself: bool = False) -> Path:
    """``path`` (absolute) if no folder between its folder and it (``itself``: nor it) is a link, and it does
    not lead out of its folder with ``..``; raises :class:`LinkRefused`."""
    path = Path(os.path.abspath(path))
    folder = folder_of(path) or path.parent
    if any(part == ".." for part in Path(os.path.relpath(path, folder)).parts):
        raise LinkRefused(path, folder)
    below = path if itself else path.parent
    while below != folder and folder in below.parents:
        if _is_link(below):
            raise LinkRefused(below, folder)
        below = below.parent
    return path


def makedirs(folder: Path) -> Path:
    """Create ``folder`` and its missing parents, refusing a link among the folders made or passed through."""
    folder = check(folder, itself=True)
    folder.mkdir(parents=True, exist_ok=True)
    return check(folder, itself=True)


def remove(path: Path) -> bool:
    """Delete the file ``path`` (a link: the link itself, never its target); False if there was none."""
    path = check(path)
    try:
        os.unlink(path)
    except FileNotFoundError:
        return False
    return True


def listing(folder: Path, pattern: str) -> list[Path]:
    """The entries of ``folder`` matching ``pattern``, sorted; none if it does not exist; a link refused."""
    folder = check(folder, itself=True)
    return sorted(folder.glob(pattern)) if folder.is_dir() else []


def open_lock(path: Path) -> int:
    """A descriptor of the lock file ``path`` (created if missing), never through a link."""
    path = check(path)
    try:
        return os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
    except OSError as err:
        if _is_link(path):
            raise LinkRefused(path, path.parent) from None
        raise err
