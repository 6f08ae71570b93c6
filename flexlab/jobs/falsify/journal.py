"""A falsification job's record of its completed rounds, so a killed job resumes where it stopped.

``rounds.jsonl`` in the job folder (``rounds_<label>.jsonl`` for each of ``falsify.loops``): a first line
naming the search it records (a hash of the config without the keys that do not change a search's points
or robustness: where and on how many threads the simulations run, how many counterexamples are replayed,
the run's name and folders), then one line per completed round of a search: its index in
:func:`flexlab.jobs.falsify.search.cases`, its points, their robustness (floats as JSON writes them, which
read back to the same floats) and the seconds it took.  A line is written whole and flushed when its round
completes; a job killed while writing one leaves a torn last line, which is
dropped.  Rerun in the same folder, the job reads the rounds back (:meth:`Journal.rounds`) and the search
continues from them (:func:`flexlab.jobs.falsify.search.search`): the samplers are seeded, the simulations
deterministic, so the result is the uninterrupted job's.  A journal of another search is refused with one
line naming it (exit 2), before any simulation.  A complete job removes its journals (``searches.csv`` has
every search's result; the journal has every point, too many to publish).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from flexlab.config.schema import FlexlabConfig
from flexlab.registry.rules import ConfigError
from flexlab.runs.provenance import config_hash
from flexlab.runs.runfiles import ROUNDS as NAME
from flexlab.runs.testhook import reached

KEY = "hydra.run.dir"  # the journal lives in the job folder: another folder starts afresh


def search_key(cfg: FlexlabConfig) -> str:
    """The hash of what a falsification job's searches depend on."""
    f = dataclasses.replace(cfg.falsify, backend="serial", workers=0, ray_address=None, threads=1, replays=0)
    run = dataclasses.replace(cfg.run, name="falsify", publish_dir=None)
    return config_hash(dataclasses.replace(cfg, falsify=f, run=run))


class Journal:
    """The rounds recorded in ``folder``'s journal (read when opened), and the file the next ones go to."""

    def __init__(self, folder: Path, cfg: FlexlabConfig, loop: str = ""):
        self.path, self.key = self.file(folder, loop), search_key(cfg)
        self._rounds: dict[int, list[tuple[np.ndarray, np.ndarray, float]]] = {}
        whole = self._read()
        with self.path.open("r+b" if self.path.exists() else "wb") as f:
            f.truncate(whole)  # a torn last line goes
        self._file = self.path.open("a", encoding="utf-8")
        if whole == 0:
            self._write({"search": self.key})

    def _read(self) -> int:
        """Read the recorded rounds; the bytes of whole lines."""
        if not self.path.exists():
            return 0
        if not self.path.is_file():
            raise ConfigError(KEY, str(self.path.parent), f"its {NAME} is not a file: move it away or choose "
                              "another hydra.run.dir")
        data, whole = self.path.read_bytes(), 0
        for k, line in enumerate(data.split(b"\n")[:-1]):  # the part after the last newline is torn
            try:
                entry = json.loads(line)
            except ValueError:
                break
            if k == 0:
                if entry.get("search") != self.key:
                    raise ConfigError(KEY, str(self.path.parent), f"its {NAME} records another search "
                                      "(another config): move it away or choose another hydra.run.dir")
            else:
                self._rounds.setdefault(entry["index"], []).append(
                    (np.array(entry["points"], float).reshape(len(entry["rho"]), -1), np.array(entry["rho"], float),
                     float(entry["wall_s"])))
            whole += len(line) + 1
        return whole

    @staticmethod
    def file(folder: Path, loop: str = "") -> Path:
        """The journal of the job in ``folder`` (of its loop ``loop``: a file of its own)."""
        return Path(folder) / (NAME if not loop else NAME.replace(".", f"_{loop}.", 1))

    @classmethod
    def remove(cls, folder: Path, loop: str = "") -> None:
        """Remove the journal once the job is complete (its every point would make a published report heavy)."""
        cls.file(folder, loop).unlink(missing_ok=True)

    def rounds(self, index: int) -> list[tuple[np.ndarray, np.ndarray, float]]:
        """Search ``index``'s recorded rounds: (points, robustness, seconds) each, in the order they ran."""
        return list(self._rounds.get(index, []))

    def append(self, index: int, points: np.ndarray, rho: np.ndarray, wall_s: float) -> None:
        """Record a completed round of search ``index``."""
        self._write({"index": index, "points": np.asarray(points, float).tolist(),
                     "rho": np.asarray(rho, float).tolist(), "wall_s": wall_s})
        self._rounds.setdefault(index, []).append((np.asarray(points, float), np.asarray(rho, float), wall_s))
        reached(f"round:{index}:{sum(len(r) for _, r, _ in self._rounds[index])}")

    def _write(self, entry: dict) -> None:
        self._file.write(json.dumps(entry) + "\n")
        self._file.flush()  # in the kernel's hands: a killed process loses nothing written

    def close(self) -> None:
        """Close the file (the journal stays until the job is complete: :meth:`remove`)."""
        self._file.close()
