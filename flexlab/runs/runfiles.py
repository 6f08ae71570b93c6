"""The layout of a run folder, and crash-safe writing into it.

The one place that names a run's files; writers and readers (reports, sweep
aggregation, resume) both use it.  Every file is written to a temporary name
in the same folder and renamed, so a crash never leaves a half-written result;
the temporary files a killed writer leaves are removed by the next writer of
the folder (:func:`remove_stale_tmp`).  Nothing is written, created or deleted
through a symbolic link inside the folder (:mod:`flexlab.runs.infolder`).  Files
get the permissions the umask allows, as ``open()`` would give them.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from omegaconf import OmegaConf

from flexlab.runs import infolder, runlock, testhook

if TYPE_CHECKING:
    import pandas as pd

TIMESERIES = "timeseries.parquet"
TIMESERIES_CSV = "timeseries.csv"  # the same table as CSV, on request (python -m flexlab.rerender RUN_DIR --csv)
METRICS = "metrics.json"
REPORT = "report.md"
CONFIG = "config.yaml"
CLAIMS = "claims.json"
CROSSCHECK = "crosscheck.json"  # with sim.crosscheck: the run repeated by a second integrator, compared
FIGURES = "figures"
# Written last by every job: its presence (with a matching config hash) means
# the job's result is complete, so a resumed sweep may skip it.
PROVENANCE = "provenance.json"
HYDRA_OVERRIDES = ".hydra/overrides.yaml"  # a job's overrides, written by Hydra before it starts
# Monte Carlo inside one job
SAMPLES = "samples.parquet"  # one row per simulation
FALSIFICATION = "falsification.csv"  # a falsification job's table: per spec, radius and method
SEARCHES = "searches.csv"  # a falsification job's searches, one row each
REPLAYS = "replays"  # a falsification job's counterexamples, each a run folder
ROUNDS = "rounds.jsonl"  # a falsification job's completed rounds, what a rerun resumes from
TRIALS = "trials.csv"  # a semiglobal job's gain settings, one row each
GAINS = "gains"  # a semiglobal job's gains found, a controller option per radius
RADIUS_SUMMARY = "radius_summary.csv"
# Sweep folder (the parent of the job folders)
MULTIRUN = "multirun.yaml"  # Hydra's copy of the sweep's config
SUMMARY_PARQUET = "summary.parquet"  # the comparison table, a row per job
SUMMARY_CSV = "summary.csv"


@dataclass(frozen=True)
class RunFolder:
    """A run folder: the names of its files, and whether it holds a complete result."""
    root: Path

    @property
    def timeseries(self) -> Path:
        """``timeseries.parquet``: ``t`` and every logged signal, a row per output time."""
        return self.root / TIMESERIES

    @property
    def timeseries_csv(self) -> Path:
        """``timeseries.csv``: the same table as CSV, written on request."""
        return self.root / TIMESERIES_CSV

    @property
    def metrics(self) -> Path:
        """``metrics.json``: the run's numbers (or a failed job's status and message)."""
        return self.root / METRICS

    @property
    def report(self) -> Path:
        """``report.md``: what was run and what came out, for a reader."""
        return self.root / REPORT

    @property
    def config(self) -> Path:
        """``config.yaml``: every value of the validated config."""
        return self.root / CONFIG

    @property
    def claims(self) -> Path:
        """``claims.json``: the judged claims."""
        return self.root / CLAIMS

    @property
    def crosscheck(self) -> Path:
        """``crosscheck.json``: the run repeated by a second integrator, compared (with sim.crosscheck)."""
        return self.root / CROSSCHECK

    @property
    def figures(self) -> Path:
        """``figures/``: the run's PNG figures."""
        return self.root / FIGURES

    @property
    def provenance(self) -> Path:
        """``provenance.json``: where the result came from, written last (the completion marker)."""
        return self.root / PROVENANCE

    @property
    def hydra_overrides(self) -> Path:
        """``.hydra/overrides.yaml``: the job's overrides, as Hydra recorded them."""
        return self.root / HYDRA_OVERRIDES

    @property
    def samples(self) -> Path:
        """``samples.parquet``: a Monte Carlo job's table, a row per simulation."""
        return self.root / SAMPLES

    @property
    def radius_summary(self) -> Path:
        """``radius_summary.csv``: a Monte Carlo job's per-radius table."""
        return self.root / RADIUS_SUMMARY

    def complete_hash(self) -> str | None:
        """Config hash of the complete result in this folder, or None if there is none."""
        if not (self.provenance.exists() and self.metrics.exists()):
            return None
        try:
            record = read_json(self.provenance)
        except (OSError, ValueError):
            return None
        return record.get("config_hash") if record.get("complete") else None


@dataclass(frozen=True)
class SweepFolder:
    """A multirun folder: Hydra's ``multirun.yaml``, one sub-folder per job, the comparison report."""

    root: Path

    @property
    def multirun(self) -> Path:
        """``multirun.yaml``: Hydra's copy of the sweep's config."""
        return self.root / MULTIRUN

    @property
    def summary_parquet(self) -> Path:
        """``summary.parquet``: the sweep's table, a row per job."""
        return self.root / SUMMARY_PARQUET

    @property
    def summary_csv(self) -> Path:
        """``summary.csv``: the same table as CSV."""
        return self.root / SUMMARY_CSV

    @property
    def report(self) -> Path:
        """``report.md``: the sweep's comparison report."""
        return self.root / REPORT

    @property
    def figures(self) -> Path:
        """``figures/``: the sweep's PNG figures."""
        return self.root / FIGURES

    def jobs(self) -> dict[int, RunFolder]:
        """Job folders by job number, finished or not, wherever ``hydra.sweep.subdir`` put them: a folder with
        Hydra's ``.hydra/hydra.yaml`` is a job (its number is the ``hydra.job.num`` recorded there); a
        numbered sub-folder without one is the job of that number (killed before Hydra wrote it).  A folder
        without ``multirun.yaml`` (a sweep made before Hydra kept one) is searched one level deep only."""
        found: dict[int, RunFolder] = {}
        deepest = len(self.root.parts) + (JOB_DEPTH if self.multirun.exists() else 1)
        for root, dirs, _ in os.walk(self.root):
            here = Path(root)
            if here != self.root and (num := _job_number(here, here.parent == self.root)) is not None:
                found.setdefault(num, RunFolder(here))
                dirs[:] = []  # a job's own sub-folders are its own (figures, variants)
                continue
            keep = len(here.parts) < deepest
            dirs[:] = sorted(d for d in dirs if keep and not d.startswith(".") and d != FIGURES)
        return dict(sorted(found.items()))


JOB_DEPTH = 8  # how deep below a sweep folder its jobs are looked for (a subdir of overrides may hold '/')
_HYDRA_JOB_NUM = re.compile(r"^  job:\n(?:    .*\n)*?    num: (\d+)$", re.MULTILINE)


def _job_number(folder: Path, direct: bool) -> int | None:
    """The job number Hydra recorded in ``folder/.hydra/hydra.yaml``; else the folder's own number, if a
    direct sub-folder of the sweep (``direct``) is named by one; else None (not a job folder)."""
    try:
        text = (folder / ".hydra" / "hydra.yaml").read_text(encoding="utf-8")
    except OSError:
        return int(folder.name) if direct and folder.name.isdigit() else None
    found = _HYDRA_JOB_NUM.search(text)
    return int(found.group(1)) if found else None


COMPARISON = "comparison.json"
VARIANTS = "variants"


@dataclass(frozen=True)
class ComparisonFolder:
    """A comparison job: its report, summary and figures, and one run folder per variant."""

    root: Path

    @property
    def report(self) -> Path:
        """``report.md``: the comparison report."""
        return self.root / REPORT

    @property
    def summary(self) -> Path:
        """``comparison.json``: the comparison's numbers as plain data."""
        return self.root / COMPARISON

    @property
    def figures(self) -> Path:
        """``figures/``: the comparison's PNG figures."""
        return self.root / FIGURES

    def variant(self, label: str) -> RunFolder:
        """The run folder of the variant ``label`` (``variants/<label>/``)."""
        return RunFolder(self.root / VARIANTS / label)


RUN, SWEEP, COMPARISON_JOB, MONTECARLO_JOB, CERTIFICATE = "run", "sweep", "comparison", "montecarlo", "certificate"
KIND_KEY = "kind"  # provenance.json: the kind of job that wrote the folder (flexlab.jobs.kinds), its marker
FOLDER_OF_JOB = {"simulate": RUN, "certify": CERTIFICATE, "montecarlo": MONTECARLO_JOB, "compare": COMPARISON_JOB}


def folder_kind(folder: Path) -> str | None:
    """What a result folder holds, told by its own marker: ``multirun.yaml`` (Hydra's, a sweep), else the job
    kind its ``provenance.json`` names (one of the kinds above, or the job kind's own name).

    A folder whose provenance names no kind (written before provenance did, or by a job killed before it
    finished) is told by its files; a job's own folder is never a sweep (``mkdir RUN/0`` leaves a run a run).
    """
    root = Path(folder)
    if not root.is_dir():
        return None
    if SweepFolder(root).multirun.exists():
        return SWEEP
    run = RunFolder(root)
    try:
        record = read_json(run.provenance)
    except (OSError, ValueError):
        record = None
    if isinstance(record, dict) and record.get(KIND_KEY):
        return FOLDER_OF_JOB.get(record[KIND_KEY], record[KIND_KEY])
    if ComparisonFolder(root).summary.exists():
        return COMPARISON_JOB
    if any(job.provenance.exists() for job in SweepFolder(root).jobs().values()):
        return SWEEP  # numbered job folders of a sweep that kept no multirun.yaml
    if run.samples.exists():
        return MONTECARLO_JOB
    if run.config.exists() and run.timeseries.exists():
        return RUN
    if run.config.exists() and run.claims.exists() and not run.metrics.exists():
        return CERTIFICATE
    return None


TMP_SUFFIX = ".tmp"
_umask_lock = threading.Lock()


def file_mode() -> int:
    """0o666 less the process umask: the mode ``open()`` gives a new file (mkstemp gives 0o600)."""
    try:  # Linux: read it without changing it
        status = Path("/proc/self/status").read_text()
        umask = int(next(line.split()[1] for line in status.splitlines() if line.startswith("Umask:")), 8)
    except (OSError, StopIteration, ValueError):
        with _umask_lock:
            umask = os.umask(0o022)
            os.umask(umask)
    return 0o666 & ~umask


def _tmp_beside(path: Path) -> Path:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TMP_SUFFIX, dir=path.parent)
    os.fchmod(fd, file_mode())
    os.close(fd)
    return Path(tmp)


def _atomic(path: Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it over ``path``."""
    path = infolder.check(path)
    infolder.makedirs(path.parent)
    tmp = _tmp_beside(path)
    try:
        write(tmp)
        testhook.reached(f"writing:{path.name}")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    testhook.reached(f"wrote:{path.name}")
    return path


def remove_stale_tmp(folder: Path) -> list[Path]:
    """Remove the temporary files killed writers left in ``folder`` and below; return them.

    Call it holding the folder's lock (:mod:`flexlab.runs.runlock`): then no live
    writer owns any of them.  Sub-folders with a lock of their own (the job
    folders of a sweep) are left to their own writers.
    """
    removed = []
    for root, dirs, files in os.walk(folder):
        dirs[:] = [d for d in dirs if not (Path(root) / d / runlock.LOCK_NAME).exists()]
        for name in files:
            if name.startswith(".") and name.endswith(TMP_SUFFIX):
                infolder.remove(Path(root) / name)
                removed.append(Path(root) / name)
    return removed


def write_text(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (temporary name, then rename)."""
    return _atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def jsonable(value: Any) -> Any:
    """Plain JSON values; NaN and inf become null (JSON has no NaN)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, data: Any) -> Path:
    """Write ``data`` as JSON atomically; NaN and inf as null."""
    return write_text(path, json.dumps(jsonable(data), indent=2) + "\n")


def read_json(path: Path) -> Any:
    """The JSON file at ``path``."""
    return json.loads(Path(path).read_text(encoding="utf-8"))


def write_parquet(path: Path, frame: pd.DataFrame) -> Path:
    """Write a table as parquet atomically."""
    return _atomic(path, lambda tmp: frame.to_parquet(tmp, index=False))


def write_csv(path: Path, frame: pd.DataFrame) -> Path:
    """Write a table as CSV atomically."""
    return _atomic(path, lambda tmp: frame.to_csv(tmp, index=False))


class TableStream:
    """Append rows to a parquet table as they come, without holding them all.

    Rows go to a temporary file in batches of ``flush_every`` (bounded memory);
    :meth:`close` renames it onto ``path``, so a reader never sees a partial
    table under the final name.  Every row must have the same keys and types.
    """

    def __init__(self, path: Path, flush_every: int = 50):
        import pyarrow.parquet as pq  # slow to import: only a streamed table (Monte Carlo) needs it

        self.path = infolder.check(path)
        infolder.makedirs(self.path.parent)
        self._tmp, self._pq, self._writer = _tmp_beside(self.path), pq, None
        self._rows: list[dict] = []
        self.flush_every, self.count = max(1, int(flush_every)), 0

    def append(self, row: dict) -> None:
        """Add one row; a full batch goes to the temporary file."""
        self._rows.append(row)
        self.count += 1
        if len(self._rows) >= self.flush_every:
            self._flush()
        testhook.reached(f"row:{self.path.name}")

    def _flush(self) -> None:
        import pyarrow as pa  # slow to import: only a streamed table (Monte Carlo) needs it

        if not self._rows:
            return
        table = pa.Table.from_pylist(self._rows, schema=self._writer.schema if self._writer else None)
        if self._writer is None:
            self._writer = self._pq.ParquetWriter(self._tmp, table.schema)
        self._writer.write_table(table)
        self._rows = []

    def close(self) -> Path:
        """Write the last rows and rename the table into place (a table without rows is an error)."""
        self._flush()
        if self._writer is None:
            raise ValueError(f"no rows were written to {self.path}")
        self._writer.close()
        os.replace(self._tmp, infolder.check(self.path))
        testhook.reached(f"wrote:{self.path.name}")
        return self.path

    def abort(self) -> None:
        """Drop the partial table: nothing appears under its final name."""
        if self._writer is not None:
            self._writer.close()
        self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> "TableStream":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def read_yaml(path: Path) -> Any:
    """A YAML file as plain containers, interpolations left unresolved (a run's recorded config)."""
    return OmegaConf.to_container(OmegaConf.load(Path(path)), resolve=False)


def copy_file(source: Path, path: Path) -> Path:
    """Copy ``source`` to ``path`` atomically."""
    return _atomic(path, lambda tmp: shutil.copyfile(source, tmp))


def write_figure(path: Path, fig) -> Path:
    """Save a matplotlib figure as PNG atomically."""
    return _atomic(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))


def check_writable(folder: Path) -> None:
    """Raise OSError unless files can be created in ``folder``, or in its nearest existing ancestor
    if it does not exist yet (nothing is created).  A real probe: permission bits say nothing to
    root, nor on a read-only mount."""
    folder = Path(folder).absolute()
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise NotADirectoryError(20, "Not a directory", str(folder))
    fd, probe = tempfile.mkstemp(prefix=".probe.", suffix=TMP_SUFFIX, dir=folder)
    os.close(fd)
    os.unlink(probe)
