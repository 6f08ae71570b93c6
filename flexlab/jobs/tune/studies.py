"""A tuning job's ``study.db``: checked before use, so a damaged or foreign file is one line, not a traceback.

The file must be absent, empty, or an intact SQLite database whose Optuna studies are all this config's
(``tune-<hash>-seed<k>``, a refinement's ``tune-<hash>-seed<k>-refine<n>``); a folder, random bytes, a truncated database, another experiment's study or a
trial without its row is refused with a :class:`ConfigError` naming the file (exit 2), before any trial.
"""

from __future__ import annotations

import math
import sqlite3
from pathlib import Path

from flexlab.config.validate import ConfigError

KEY = "hydra.run.dir"  # the study lives in the job folder: another folder starts afresh
HEADER = b"SQLite format 3\x00"
MOVE = "move it away or choose another hydra.run.dir"


def check(path: Path, name: str) -> None:
    """Refuse a ``study.db`` that is not an intact Optuna database of the study ``name`` (its seeds)."""
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        return
    if not path.is_file():
        raise ConfigError(KEY, str(path.parent), f"its {path.name} is not a file: {MOVE}")
    with path.open("rb") as f:
        head = f.read(len(HEADER))
    if not head:
        return
    if head != HEADER:
        raise ConfigError(KEY, str(path.parent), f"its {path.name} is not an SQLite database: {MOVE}")
    try:
        with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
            verdict = db.execute("PRAGMA quick_check").fetchone()[0]
            tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            names = [r[0] for r in db.execute("SELECT study_name FROM studies")] if "studies" in tables else None
    except sqlite3.DatabaseError as err:
        raise ConfigError(KEY, str(path.parent), f"its {path.name} is damaged ({err}): {MOVE}") from None
    if verdict != "ok":
        raise ConfigError(KEY, str(path.parent), f"its {path.name} is damaged ({verdict}): {MOVE}")
    if tables and names is None:
        raise ConfigError(KEY, str(path.parent), f"its {path.name} is not an Optuna study database: {MOVE}")
    foreign = sorted(n for n in names or [] if not n.startswith(f"{name}-seed"))
    if foreign:
        raise ConfigError(KEY, str(path.parent), f"its {path.name} holds another experiment's study ({foreign[0]}; "
                          f"this config's is {name}): {MOVE}")


def open_storage(path: Path):
    """Optuna's SQLite storage on ``path``, journaled in WAL mode with ``synchronous=NORMAL``: a commit no
    longer waits for the disk (an Optuna trial is a dozen commits), and a killed process still loses nothing
    committed (only a power cut may lose the last commits, and a resumed study re-runs what is missing)."""
    import optuna  # slow to import: only a tuning job pays for it
    from sqlalchemy import event  # Optuna's own dependency: only a tuning job pays for it

    storage = optuna.storages.RDBStorage(f"sqlite:///{Path(path).absolute()}")

    def pragmas(connection, _record):
        connection.execute("PRAGMA journal_mode=WAL")
        connection.execute("PRAGMA synchronous=NORMAL")

    event.listen(storage.engine, "connect", pragmas)
    storage.engine.dispose()  # connections opened before the listener: closed, the next ones get the pragmas
    return storage


def close(storage) -> None:
    """Close the storage's connections: the last one checkpoints the WAL into ``study.db``, which is then whole
    on its own (copied or moved without its ``-wal`` file)."""
    storage.engine.dispose()


def stored_row(trial) -> dict:
    """A finished trial's row, NaN where JSON kept null; a trial without one: the file was edited."""
    row = trial.user_attrs.get("row")
    if not isinstance(row, dict):
        raise ConfigError(KEY, "study.db", f"its trial {trial.number} has no row (the file was edited): {MOVE}")
    return {k: (math.nan if v is None and k in ("objective", "budget_violation") else v) for k, v in row.items()}


__all__ = ["check", "close", "open_storage", "stored_row"]
