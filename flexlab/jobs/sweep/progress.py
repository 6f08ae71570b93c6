"""How far a sweep is: after each job, ``flexlab: sweep progress: k/N done (...)`` with an estimate of the time left.

Hydra calls a callback's ``on_job_end`` where the job ran: in the submitting
process for the basic launcher, in the worker for joblib, Ray and submitit
(``hydra.core.utils.run_job``), and no process sees every job end.  So the
count is read from the sweep folder, which every launcher's jobs share: a job
is done when its ``provenance.json`` exists (every job writes it last,
complete or not).  N is the number of jobs the sweep's ``multirun.yaml``
defines (Hydra writes it before the first job starts; unknown for other
sweepers).  The rate counts only the jobs done since that file was written,
so jobs a resumed sweep skipped do not make the estimate look fast.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig

from flexlab.jobs.phases import duration
from flexlab.jobs.sweep.plan import planned_overrides
from flexlab.runs import runfiles


def progress_line(sweep_dir: Path, now: float | None = None) -> str:
    """The progress of the sweep in ``sweep_dir``, in one line, read from its files."""
    folder = runfiles.SweepFolder(Path(sweep_dir))
    now = time.time() if now is None else now
    start = folder.multirun.stat().st_mtime if folder.multirun.exists() else None
    plan = planned_overrides(folder.multirun)
    stamps = [job.provenance.stat().st_mtime for job in folder.jobs().values() if job.provenance.exists()]
    done = len(stamps)
    total = f"/{len(plan)}" if plan is not None else ""
    if start is None:
        return f"flexlab: sweep progress: {done}{total} done"
    fresh = sum(stamp >= start for stamp in stamps)
    elapsed = now - start
    parts = [f"{fresh} this run in {duration(elapsed)}"]
    if plan is not None and fresh and done < len(plan):
        parts.append(f"about {duration((len(plan) - done) * elapsed / fresh)} left")
    return f"flexlab: sweep progress: {done}{total} done ({'; '.join(parts)})"


class SweepProgress(Callback):
    """Registered in ``conf/config.yaml`` under ``hydra.callbacks.sweep_progress``: a line after each sweep job."""

    def on_job_end(self, config: DictConfig, job_return: Any = None, **kwargs: Any) -> None:
        """Print the sweep's progress line after a multirun's job; never fail the job for it."""
        try:
            if HydraConfig.get().mode != RunMode.MULTIRUN:
                return
            print(progress_line(Path(str(config.hydra.sweep.dir))), flush=True)
        except (OSError, ValueError) as err:  # a progress line must never fail a job
            print(f"flexlab: sweep progress unknown ({err})", file=sys.stderr)
