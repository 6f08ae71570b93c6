"""Runs and sweep jobs logged to MLflow (hydra/callbacks=mlflow), read back with MLflow's own client.

Each MLflow run is checked against the job folder's own files: a param against the config, the metrics
against ``metrics.json``, the verdict tags and robustness metrics against ``claims.json``, the artifacts
against the folder's listing.  The jobs run through Hydra in this process (``flexlab.__main__.main``), as
``python -m flexlab`` runs them, so the option ``hydra/callbacks=mlflow`` is composed and called by Hydra.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from flexlab.config import compose
from flexlab.jobs.run import simulate
from flexlab.runs import jobstate, provenance, runfiles, tracking
from tests.support import ROOT
from tests.support.sweep import TINY


SHORT = ["+experiment=paper", "sim.T=2", "metrics.final_window_s=1"]


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    """One store for the module's tests (MLflow makes its tables once)."""
    return tmp_path_factory.mktemp("mlflow")


def paper_dict(*overrides: str):
    """The paper config as Hydra composes it (no ``hydra`` node: the callback logs the job's own keys)."""
    return compose(["+experiment=paper", *overrides])


def client(store: Path):
    """MLflow's own client of the store."""
    from mlflow.tracking import MlflowClient  # the extra flexlab[mlflow] (in [test]); slow to import: the slow tests only

    return MlflowClient(tracking_uri=tracking.store_uri(store))


def runs_of(store: Path, experiment: str) -> list:
    found = client(store).get_experiment_by_name(experiment)
    return client(store).search_runs([found.experiment_id], order_by=["attributes.start_time ASC"]) if found else []


def flexlab_main(monkeypatch, tmp_path: Path, *args: str) -> None:
    """``python -m flexlab ARGS`` through Hydra in this process, from ``tmp_path``."""
    import flexlab.__main__ as entry  # its import registers the sweeper and launcher: only the tests that run it

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["flexlab", *args, f"--config-path={ROOT / 'conf'}"])
    entry.main()


def assert_logged_as_its_folder(run, folder: Path, store: Path) -> None:
    """The MLflow run holds what the job folder's files say."""
    metrics, claims = runfiles.read_json(folder / "metrics.json"), runfiles.read_json(folder / "claims.json")
    assert run.data.metrics["max_abs_s1_final"] == metrics["max_abs_s1_final"]
    assert {k: v for k, v in run.data.metrics.items() if not k.startswith("robustness.")} == \
        {k: v for k, v in metrics.items() if isinstance(v, float | int) and not isinstance(v, bool)}
    assert {k.removeprefix("verdict."): v for k, v in run.data.tags.items() if k.startswith("verdict.")} == \
        {c["id"]: c["verdict"] for c in claims}
    assert {k.removeprefix("robustness."): v for k, v in run.data.metrics.items() if k.startswith("robustness.")} == \
        {c["id"]: c["robustness"] for c in claims if c.get("robustness") is not None}
    assert run.data.tags["flexlab.folder"] == str(folder.absolute())
    assert run.data.tags["flexlab.config_hash"] == runfiles.read_json(folder / "provenance.json")["config_hash"]
    artifacts = {a.path for a in client(store).list_artifacts(run.info.run_id)}
    assert {"report.md", "claims.json", "metrics.json", "config.yaml", "provenance.json"} <= artifacts
    figures = {a.path for a in client(store).list_artifacts(run.info.run_id, "figures")}
    assert figures == {f"figures/{p.name}" for p in (folder / "figures").glob("*.png")}


@pytest.mark.slow
def test_a_run_is_logged_with_its_config_metrics_verdicts_report_and_figures(store, tmp_path, monkeypatch):
    folder = tmp_path / "run"
    flexlab_main(monkeypatch, tmp_path, *SHORT, "controller.c1=3.25", "run.name=tracked", "hydra/callbacks=mlflow",
                 f"hydra.callbacks.mlflow.store={store}", f"hydra.run.dir={folder}")
    [run] = runs_of(store, "tracked")
    assert run.info.status == "FINISHED" and run.info.run_name == "run" and "flexlab.sweep" not in run.data.tags
    assert run.data.params["controller.c1"] == "3.25"
    assert run.data.params["observer.L"] == "[12.0, 40.0, -6.0, -32.0]"  # a list: one param, as JSON
    assert run.data.params["run.name"] == "tracked"
    assert (folder / "figures").is_dir()
    assert_logged_as_its_folder(run, folder, store)
    # The same folder once more (a resumed sweep's skipped job): not logged twice.
    tracker = tracking.MlflowTracking(store=str(store))
    assert tracker.log(paper_dict("run.name=tracked"), folder) is None
    assert len(runs_of(store, "tracked")) == 1


@pytest.mark.slow
def test_a_run_that_raises_is_a_failed_run_with_its_message(store, tmp_path, monkeypatch):
    def execute(cfg, **options):
        raise RuntimeError("injected failure")

    monkeypatch.setattr(simulate, "execute", execute)  # the module the simulation kind calls
    monkeypatch.setenv("HYDRA_FULL_ERROR", "1")  # as python -m flexlab sets it: Hydra raises, not exits
    with pytest.raises(RuntimeError, match="injected failure"):  # Hydra raises it again once the callbacks ran
        flexlab_main(monkeypatch, tmp_path, *SHORT, "run.name=raising", "hydra/callbacks=mlflow",
                     f"hydra.callbacks.mlflow.store={store}", f"hydra.run.dir={tmp_path / 'run'}")
    [run] = runs_of(store, "raising")
    assert (run.info.status, run.data.tags["flexlab.status"], run.data.tags["flexlab.message"]) == \
        ("FAILED", "error", "RuntimeError: injected failure")
    assert run.data.params["controller.c1"] == "4.5" and not run.data.metrics


def test_a_job_without_a_result_is_a_failed_run_and_a_job_that_did_not_run_here_is_none(tmp_path):
    cfg = tracking.job_config(paper_dict())
    invalid = tmp_path / "invalid"
    invalid.mkdir()
    jobstate.record_failure(invalid, jobstate.INVALID, "controller.c1 = -1.0 is invalid: must be > 0")
    logged = tracking.entry(invalid, cfg)
    assert logged.failed and (logged.tags["flexlab.status"], logged.tags["flexlab.message"]) == \
        ("invalid", "controller.c1 = -1.0 is invalid: must be > 0")
    assert logged.digest == provenance.file_sha256(invalid / "provenance.json")
    assert {path.name for path, _ in logged.artifacts} == {"metrics.json", "provenance.json"}
    raised = tmp_path / "raised"  # a single run that raised: Hydra's job return says so, no provenance written
    raised.mkdir()
    logged = tracking.entry(raised, cfg, raised="RuntimeError: solver blew up")
    assert logged.failed and (logged.tags["flexlab.status"], logged.tags["flexlab.message"]) == \
        ("error", "RuntimeError: solver blew up")
    assert logged.params["controller.c1"] == "4.5" and logged.digest is None
    busy = tmp_path / "busy"  # held by another process: nothing of this job in it
    busy.mkdir()
    assert tracking.entry(busy, cfg) is None


def test_an_overlong_value_is_cut_to_mlflows_limit_and_named(tmp_path):
    (tmp_path / "provenance.json").write_text('{"complete": true, "status": "ok"}')
    logged = tracking.entry(tmp_path, {"a": "x" * (tracking.MAX_PARAM + 5), "b": {"c/d e": 1}})
    assert len(logged.params["a"]) == tracking.MAX_PARAM and logged.tags["flexlab.params_cut"] == "a"
    assert logged.params["b.c/d e"] == "1" and not logged.failed


def test_a_store_in_the_source_tree_or_mlflow_missing_stops_before_anything_runs(tmp_path, monkeypatch, capsys):
    cfg = paper_dict()
    with pytest.raises(SystemExit) as stop:
        tracking.MlflowTracking(store=str(ROOT / "conf" / "mlflow")).check(cfg)
    assert stop.value.code == 2
    assert "hydra.callbacks.mlflow.store=" in capsys.readouterr().err
    real = tracking.importlib.util.find_spec
    monkeypatch.setattr(tracking.importlib.util, "find_spec", lambda name: None if name == "mlflow" else real(name))
    with pytest.raises(SystemExit):
        tracking.MlflowTracking(store=str(tmp_path / "store")).check(cfg)
    assert "pip install 'flexlab[mlflow]'" in capsys.readouterr().err
    assert not (tmp_path / "store").exists()


def test_flatten_keeps_lists_and_empty_sections_as_values():
    assert tracking.flatten({"a": {"b": 1, "c": [1, 2]}, "d": {}, "e": None}) == \
        {"a.b": 1, "a.c": [1, 2], "d": {}, "e": None}
    assert [tracking.as_text(v) for v in ("eso", 1.5, [1, 2], None, True)] == ["eso", "1.5", "[1, 2]", "null", "true"]


@pytest.mark.slow
def test_a_sweep_logs_one_run_per_job_the_invalid_one_failed(store, tmp_path, monkeypatch):
    sweep = tmp_path / "sweep"
    flexlab_main(monkeypatch, tmp_path, "-m", *TINY, "controller.c1=4.5,-1", "run.name=swept", "hydra/launcher=basic",
                 "hydra.callbacks.sweep_report.validate_first=false", "hydra/callbacks=mlflow",
                 f"hydra.callbacks.mlflow.store={store}", f"hydra.sweep.dir={sweep}")
    runs = {run.data.params["controller.c1"]: run for run in runs_of(store, "swept")}
    assert sorted(runs) == ["-1", "4.5"]  # as composed: the invalid value never became the schema's float
    assert runs["4.5"].info.status == "FINISHED" and runs["4.5"].info.run_name == "sweep/0"
    assert {run.data.tags["flexlab.sweep"] for run in runs.values()} == {str(sweep)}
    assert_logged_as_its_folder(runs["4.5"], sweep / "0", store)
    assert (runs["-1"].info.status, runs["-1"].data.tags["flexlab.status"]) == ("FAILED", "invalid")
    assert "controller.c1" in runs["-1"].data.tags["flexlab.message"]
