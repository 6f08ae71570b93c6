"""Sweeps composed once in the submitting process: the jobs' configs, a resume that starts nothing, a report
made again only when its inputs changed."""

from __future__ import annotations

import pandas as pd
import pytest
from omegaconf import OmegaConf

from flexlab.jobs.sweep import callback, plan
from flexlab.runs import provenance, runfiles
from tests.support.sweep import TINY, flexlab

pytestmark = pytest.mark.slow  # every test here runs flexlab in subprocesses or sweeps


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("resume")
    flexlab("-m", *TINY, "controller.c1=4,5", "controller.c4=9,18", f"hydra.sweep.dir={root / 'sweep'}", cwd=root)
    return root / "sweep"


def test_jobs_composed_once_are_hydras_own_compositions(sweep):
    """Group overrides (two options of the controller group) and values: every job equals Hydra's full
    composition, and the defaults were composed once per option."""
    master = OmegaConf.load(sweep / runfiles.MULTIRUN)
    jobs = [[f"controller={option}", f"controller.c1={c1}", "sim.T=2", "+experiment=paper"]
            for option in ("nn_dsc", "nn_dsc_tied") for c1 in (4.0, 7.5)]
    with plan.config_loader() as loader:
        composer = plan.JobComposer(loader, master)
        fast = [OmegaConf.to_container(composer.compose(j), resolve=False) for j in jobs]
        full = [OmegaConf.to_container(composer.full(j), resolve=False) for j in jobs]
    assert fast == full
    assert [f["controller"]["c1"] for f in fast] == [4.0, 7.5, 4.0, 7.5]
    assert fast[0]["controller"] != fast[2]["controller"]  # the two options' defaults differ
    assert len(composer._bases) == 2 and all(base is not None for base in composer._bases.values())


def test_a_resume_of_a_complete_sweep_starts_no_job(sweep, tmp_path):
    before = {n: r.provenance.read_bytes() for n, r in runfiles.SweepFolder(sweep).jobs().items()}
    out = flexlab("-m", *TINY, "controller.c1=4,5", "controller.c4=9,18", f"hydra.sweep.dir={sweep}", cwd=tmp_path)
    assert "Joblib.Parallel" not in out.stdout + out.stderr  # no worker was started
    assert out.stdout.count("skipped (not started)") == 4 and "flexlab: paper -> " not in out.stdout
    assert {n: r.provenance.read_bytes() for n, r in runfiles.SweepFolder(sweep).jobs().items()} == before
    assert (pd.read_csv(sweep / runfiles.SUMMARY_CSV)["status"] == "ok").all()


def test_the_report_is_made_again_only_when_its_inputs_change(sweep, monkeypatch, capsys):
    monkeypatch.setattr(provenance, "git_state", lambda *a: {"commit": "c0ffee", "dirty": False})
    master = OmegaConf.load(sweep / runfiles.MULTIRUN)
    report = runfiles.SweepFolder(sweep).report

    def end(**options):
        hook = callback.SweepReportCallback(**options)
        hook._jobs = plan.planned_jobs(master)
        report.write_text(report.read_text() + "")  # untouched content, fresh mtime only if rewritten below
        stamp = report.stat().st_mtime_ns
        hook.on_multirun_end(master)
        return report.stat().st_mtime_ns != stamp, capsys.readouterr().out

    (sweep / callback.REPORT_INPUTS).unlink(missing_ok=True)
    assert end()[0]  # no record of its inputs: made
    remade, said = end()
    assert not remade and "sweep report up to date" in said
    assert end(primary_metric="rms_s1_final")[0]  # another ranking
    assert end()[0]  # and back
    report.write_text(report.read_text() + "\nedited by hand\n")
    assert end()[0]  # a report that is not the one made from these inputs
    monkeypatch.setattr(provenance, "git_state", lambda *a: {"commit": "c0ffee", "dirty": True})
    assert end()[0]  # uncommitted code: always made
