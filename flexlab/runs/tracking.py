"""Each run and sweep job logged to MLflow, where researchers already compare their experiments.

Turned on with ``hydra/callbacks=mlflow`` (``conf/hydra/callbacks/mlflow.yaml``); MLflow is optional
(``pip install 'flexlab[mlflow]'``: mlflow-skinny, no server, no UI).  When a job ends its folder is read
and becomes one MLflow run in the experiment named by ``run.name``:

- params: the job's resolved config, flattened (``controller.c1``; a list is one value, as JSON);
- metrics: the numbers of ``metrics.json``, and each claim's robustness (``robustness.P4``) when it has one;
- tags: each claim's verdict (``verdict.P4``), the job's status, kind, config hash, commit and folder;
- artifacts: ``report.md``, ``figures/``, ``claims.json``, ``metrics.json``, ``config.yaml``, ``provenance.json``.

A job that ended without a result (a sweep job ``invalid`` or ``error``, a run that raised) is logged
with MLflow status FAILED, its message as the tag ``flexlab.message``; a run refused before it started
(exit 2: an invalid config, a busy folder) ran nothing and logs nothing.  A job folder already logged
with the same ``provenance.json`` (a resumed sweep's skipped job) is not logged twice.

The store is SQLite (``sqlite:///<store>/mlflow.db``, artifacts in ``<store>/artifacts/``; MLflow 3
refuses its old ``mlruns/`` file store unless told otherwise), by default ``experiments/mlflow`` under
the working directory, git-ignored like the runs; a store inside the source tree is refused at start,
as a run folder there is.  ``tracking_uri`` names another store (a tracking server).  Only the folder's
files are read (JSON, and the figures and reports copied as they are; a link in the folder is not
followed) and nothing in it is executed.  Logging never fails a job: a store that cannot be written
is one line on stderr and the job's result stays as it is.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import re
import stat
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydra.core.utils import JobStatus
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from flexlab.runs import jobstate, provenance, runfiles, runguard

KEY = "hydra.callbacks.mlflow"
INSTALL = "pip install 'flexlab[mlflow]'"
DB = "mlflow.db"
ARTIFACTS = "artifacts"
RESULT_TAG = "flexlab.provenance_sha256"  # the logged folder's provenance.json: a result is logged once
LOGGED_FILES = (runfiles.REPORT, runfiles.CLAIMS, runfiles.METRICS, runfiles.CONFIG, runfiles.PROVENANCE)
MAX_PARAM = 6000  # MLflow's longest param value (mlflow.utils.validation.MAX_PARAM_VAL_LENGTH)
MAX_TAG = 8000  # and tag value
_KEY_CHARS = re.compile(r"[^\w\-. /]")  # what MLflow allows in a key

_CLIENTS: dict[str, Any] = {}  # one client per store in each process (the callback itself goes to sweep workers)


def flatten(tree: Any, prefix: str = "") -> dict[str, Any]:
    """Nested dicts -> ``{"a.b.c": leaf}``; a list or an empty dict is a leaf."""
    if not isinstance(tree, dict) or (not tree and prefix):
        return {prefix.rstrip("."): tree}
    out: dict[str, Any] = {}
    for name, value in tree.items():
        out.update(flatten(value, f"{prefix}{name}."))
    return out


def key(name: str) -> str:
    """``name`` with the characters MLflow refuses in a key replaced by ``_``."""
    return _KEY_CHARS.sub("_", name)


def as_text(value: Any) -> str:
    """A param's value as MLflow keeps it: a string as itself, anything else as JSON."""
    return value if isinstance(value, str) else json.dumps(value)


def number(value: Any) -> float | None:
    """``value`` as a metric: a finite int or float (a bool is not a number here)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return float(value)


def regular_file(path: Path) -> bool:
    """Is ``path`` a file of its own (not a link, which could point anywhere)?"""
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


def _read_json(path: Path) -> Any:
    if not regular_file(path):
        return None
    try:
        return runfiles.read_json(path)
    except (OSError, ValueError):
        return None


def store_uri(store: Path) -> str:
    """The SQLite tracking URI of the store folder ``store``."""
    return f"sqlite:///{Path(store).absolute() / DB}"


def sqlite_file(uri: str) -> Path | None:
    """The database file of a ``sqlite:///`` tracking URI (relative to the working directory unless absolute)."""
    return Path(uri.removeprefix("sqlite:///")).absolute() if uri.startswith("sqlite:///") else None


class MlflowTracking(Callback):
    """``hydra.callbacks.mlflow``: check the store when a run or sweep starts, log each job when it ends."""

    def __init__(self, store: str = "experiments/mlflow", tracking_uri: str | None = None,
                 experiment: str | None = None):
        self.store = Path(store).absolute()  # here, in the submitting process: sweep workers get this path
        self.tracking_uri = tracking_uri or store_uri(self.store)
        self.experiment = experiment

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        """Exit 2 in one line, before anything runs, if MLflow is missing or the store cannot be used."""
        self.check(config)

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        """The same for a sweep; the store is made here, once, before its jobs log to it."""
        self.check(config)

    def check(self, config: DictConfig) -> None:
        """MLflow is installed, a local store lies outside the source tree and is writable, the experiment is there."""
        if importlib.util.find_spec("mlflow") is None:
            runguard.refuse(f"{KEY} logs to MLflow, which is not installed: {INSTALL}")
        if (database := sqlite_file(self.tracking_uri)) is not None:
            what = f"{KEY}.store={self.store}" if self.owns_store else f"{KEY}.tracking_uri={self.tracking_uri}"
            if runguard.in_source_tree(database.parent):
                runguard.refuse(f"{what} is inside the source tree and not ignored by git: every run writes the "
                                "MLflow store (the default, experiments/mlflow, is ignored)")
            try:
                runfiles.check_writable(database.parent)
            except OSError as err:
                runguard.refuse(f"{what}: cannot write {database.parent}: {err.strerror or err}")
        try:
            self.experiment_id(self.experiment_name(config))
        except Exception as err:  # noqa: BLE001 - MLflow's errors are of many types; any one stops the run here
            runguard.refuse(f"{KEY}: cannot use the MLflow store {self.tracking_uri}: {one_line(err)}")

    @property
    def owns_store(self) -> bool:
        """Is the store flexlab's own SQLite file in ``store`` (not a ``tracking_uri`` given)?"""
        return self.tracking_uri == store_uri(self.store)

    def experiment_name(self, config: DictConfig) -> str:
        """The ``experiment`` option, else the job's ``run.name``."""
        return self.experiment or str(OmegaConf.select(config, "run.name", default="flexlab"))

    def client(self):
        """This process's ``MlflowClient`` of the store (made once; its folder created)."""
        if self.tracking_uri not in _CLIENTS:
            if (database := sqlite_file(self.tracking_uri)) is not None:
                database.parent.mkdir(parents=True, exist_ok=True)
            # mlflow is optional (flexlab[mlflow]) and slow to import: only when tracking is on
            from mlflow.tracking import MlflowClient

            _CLIENTS[self.tracking_uri] = MlflowClient(tracking_uri=self.tracking_uri)
        return _CLIENTS[self.tracking_uri]

    def experiment_id(self, name: str) -> str:
        """The id of the experiment ``name``, made if missing (another sweep worker may make it first)."""
        client = self.client()
        found = client.get_experiment_by_name(name)
        if found is not None:
            return found.experiment_id
        location = None
        if self.owns_store:
            location = (self.store / ARTIFACTS / re.sub(r"[^A-Za-z0-9_.-]", "_", name)).as_uri()
        try:
            return client.create_experiment(name, artifact_location=location)
        except Exception:  # noqa: BLE001 - made meanwhile by another worker: it is there now, or this raises
            found = client.get_experiment_by_name(name)
            if found is None:
                raise
            return found.experiment_id

    def on_job_end(self, config: DictConfig, job_return: Any = None, **kwargs: Any) -> None:
        """Log the job's folder as one MLflow run; a failure to log is one line, never the job's failure."""
        folder = Path(str(config.hydra.runtime.output_dir))
        try:
            run_id = self.log(config, folder, job_return)
        except Exception as err:  # noqa: BLE001 - the job's result is written: tracking must not undo it
            print(f"flexlab: {folder} not logged to MLflow ({self.tracking_uri}): {one_line(err)}", file=sys.stderr)
            return
        if run_id is not None:
            print(f"flexlab: logged to MLflow: experiment {self.experiment_name(config)!r}, run {run_id}", flush=True)

    def log(self, config: DictConfig, folder: Path, job_return: Any = None) -> str | None:
        """The id of the MLflow run made for the job in ``folder``; None when there was nothing to log."""
        raised = None
        if job_return is not None and job_return.status == JobStatus.FAILED:
            # The field: Hydra's return_value property raises a failed job's exception again.
            raised = one_line(job_return._return_value)
        found = entry(folder, job_config(config), raised)
        if found is None:
            return None
        client = self.client()
        experiment = self.experiment_id(self.experiment_name(config))
        if found.digest and client.search_runs([experiment], f"tags.`{RESULT_TAG}` = '{found.digest}'",
                                               max_results=1):
            return None  # logged already (a resumed sweep's skipped job)
        if (sweep := sweep_folder(config)) is not None:
            found.tags["flexlab.sweep"] = str(sweep)  # the sweep's jobs: one filter in MLflow's search
        run = client.create_run(experiment, run_name=run_name(folder, sweep), tags=found.tags)
        run_id = run.info.run_id
        try:
            from mlflow.entities import Metric, Param  # imported by client() already: MLflow is optional

            # The client splits a batch into MLflow's limits (100 params or tags per call).
            client.log_batch(run_id, metrics=[Metric(k, v, run.info.start_time, 0) for k, v in found.metrics.items()],
                             params=[Param(k, v) for k, v in found.params.items()])
            for path, under in found.artifacts:
                client.log_artifact(run_id, str(path), under)
        except BaseException:
            client.set_terminated(run_id, "FAILED")
            raise
        client.set_terminated(run_id, "FAILED" if found.failed else "FINISHED")
        return run_id


@dataclass
class Entry:
    """What one job's MLflow run holds, read from its folder."""

    params: dict[str, str]
    metrics: dict[str, float]
    tags: dict[str, str]
    artifacts: list[tuple[Path, str | None]]  # (file, folder in the run's artifacts)
    failed: bool  # no complete result: MLflow status FAILED
    digest: str | None  # the sha256 of the folder's provenance.json


def entry(folder: Path, config: dict, raised: str | None = None) -> Entry | None:
    """The MLflow run of the job in ``folder`` run with ``config``; ``raised``: the job raised this. None when
    the folder holds no record of this job (another process holds it) and it did not raise."""
    files = runfiles.RunFolder(folder)
    record = _read_json(files.provenance)
    if not isinstance(record, dict):
        if raised is None:
            return None
        record = {}
    digest = provenance.file_sha256(files.provenance) if record else None
    git = record.get("git") or {}
    tags = {"flexlab.folder": str(folder.absolute()), "flexlab.status": str(record.get("status")),
            "flexlab.kind": str(record.get(runfiles.KIND_KEY)), "flexlab.config_hash": str(record.get("config_hash")),
            "flexlab.commit": str(git.get("commit")), "flexlab.dirty": str(git.get("dirty")),
            "flexlab.overrides": " ".join(map(str, record.get("overrides") or []))}
    if digest:
        tags[RESULT_TAG] = digest
    numbers = _read_json(files.metrics)
    numbers = numbers if isinstance(numbers, dict) else {}
    failed = raised is not None or not record.get("complete")
    if failed:
        tags["flexlab.status"] = str(numbers.get("status") or jobstate.ERROR)
        tags["flexlab.message"] = str(numbers.get("message") or raised or "")
    metrics = {key(k): float(v) for k, v in flatten(numbers).items() if number(v) is not None}
    claims = _read_json(files.claims)
    for claim in claims if isinstance(claims, list) else []:
        if isinstance(claim, dict) and "id" in claim:
            tags[key(f"verdict.{claim['id']}")] = str(claim.get("verdict"))
            if number(claim.get("robustness")) is not None:
                metrics[key(f"robustness.{claim['id']}")] = float(claim["robustness"])
    params = {key(k): as_text(v) for k, v in flatten(config).items()}
    if cut := sorted(k for k, v in params.items() if len(v) > MAX_PARAM):
        tags["flexlab.params_cut"] = " ".join(cut)  # their whole values: the artifact config.yaml
    artifacts = [(folder / name, None) for name in LOGGED_FILES if regular_file(folder / name)]
    if not files.figures.is_symlink():
        artifacts += [(f, runfiles.FIGURES) for f in sorted(files.figures.glob("*.png")) if regular_file(f)]
    return Entry({k: v[:MAX_PARAM] for k, v in params.items()}, metrics, {k: v[:MAX_TAG] for k, v in tags.items()},
                 artifacts, failed, digest)


def job_config(config: DictConfig) -> dict:
    """The job's config without Hydra's own node, every interpolation resolved."""
    task = OmegaConf.masked_copy(config, [k for k in config.keys() if k != "hydra"])
    return OmegaConf.to_container(task, resolve=True)


def sweep_folder(config: DictConfig) -> Path | None:
    """The sweep folder of a sweep's job (``hydra.sweep.dir``); None for a single run."""
    if OmegaConf.select(config, "hydra.mode", default=None) != RunMode.MULTIRUN:
        return None
    return Path(str(config.hydra.sweep.dir)).absolute()


def run_name(folder: Path, sweep: Path | None) -> str:
    """A run's folder name; a sweep job's ``<sweep folder>/<job folder>``."""
    if sweep is None or sweep not in Path(folder).absolute().parents:
        return Path(folder).name
    return f"{sweep.name}/{Path(folder).absolute().relative_to(sweep).as_posix()}"


def one_line(err: BaseException) -> str:
    """An exception's first line, with its type."""
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0]}" if text else type(err).__name__
