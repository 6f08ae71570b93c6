"""The table of job kinds: each experiment chooses the kind it is written for, and ``python -m flexlab``
runs whatever kind the table holds, a new one included, through the same guarded life of a job."""

from __future__ import annotations

import json

import pytest

import flexlab.__main__ as entry  # side effects (plugins, Hydra's sweep plugins) as on the command line
from flexlab import config
from flexlab.config import ConfigError
from flexlab.jobs import kinds
from flexlab.jobs.base import Job, JobKind
from flexlab.jobs.run import SIMULATE
from flexlab.runs import jobstate, provenance, runfiles


@pytest.mark.parametrize("experiment, kind", [
    ("paper", "simulate"), ("twolink", "simulate"), ("observer_check", "certify"), ("baselines", "compare"),
    ("scenarios", "compare"), ("fair_comparison", "fair"), ("tune", "tune"), ("montecarlo", "montecarlo"),
    ("montecarlo_params", "montecarlo"), ("falsify", "falsify"), ("semiglobal", "semiglobal"), ("ablate_tau", "simulate")])
def test_each_experiment_selects_the_kind_it_is_written_for(experiment, kind):
    cfg = config.to_typed(config.compose([f"+experiment={experiment}"]))
    assert kinds.kind_of(cfg).name == kind


def test_the_table_names_each_kind_once_and_ends_with_the_default():
    names = [k.name for k in kinds.JOB_KINDS]
    assert len(set(names)) == len(names)
    assert kinds.JOB_KINDS[-1] is SIMULATE and SIMULATE.section is None
    assert all(k.section for k in kinds.JOB_KINDS[:-1]), "only the last kind may be chosen by every config"


def test_a_kind_is_selected_by_its_section_being_set_or_equal_to_its_value():
    cfg = config.to_typed(config.compose(["+experiment=paper"]))
    assert JobKind("x", lambda job: "ok", section="run.mode", value="simulate").selects(cfg)
    assert not JobKind("x", lambda job: "ok", section="run.mode", value="certify").selects(cfg)
    assert not JobKind("x", lambda job: "ok", section="montecarlo").selects(cfg)
    assert JobKind("x", lambda job: "ok", section="sim").selects(cfg)
    assert JobKind("x", lambda job: "ok").selects(cfg)


def _new_kind(monkeypatch, run):
    """A kind the table did not have, chosen by configs with sim.integrator=dopri5, put first in the table."""
    kind = JobKind("falsify", run, section="sim.integrator", value="dopri5", seeds=lambda cfg: {"seed": 7})
    monkeypatch.setattr(kinds, "JOB_KINDS", (kind, *kinds.JOB_KINDS))
    return kind


def test_a_new_kind_in_the_table_is_run_and_recorded_like_any_job(monkeypatch, tmp_path):
    received: list[Job] = []

    def run(job: Job) -> str:
        received.append(job)
        runfiles.write_text(job.folder / "found.txt", "a counterexample\n")
        return "ok"

    _new_kind(monkeypatch, run)
    overrides = ["+experiment=paper", "sim.integrator=dopri5"]
    entry.run_job(config.compose(overrides), tmp_path, overrides, sweeping=True)
    assert [j.cfg.sim.integrator for j in received] == ["dopri5"] and received[0].overrides == overrides
    assert received[0].fork_figures is False  # the kind does not declare forked figures
    record = json.loads((tmp_path / runfiles.PROVENANCE).read_text())
    assert record["complete"] and record["status"] == "ok" and record["seeds"] == {"seed": 7}
    assert (tmp_path / "found.txt").read_text() == "a counterexample\n"
    assert record["config_hash"] == provenance.config_hash(received[0].cfg)


def test_an_invalid_config_a_kind_composes_is_one_failure_of_that_job(monkeypatch, tmp_path, capsys):
    def run(job: Job) -> str:
        raise ConfigError("falsify.spec", "G(", "is not a formula")

    _new_kind(monkeypatch, run)
    overrides = ["+experiment=paper", "sim.integrator=dopri5"]
    entry.run_job(config.compose(overrides), tmp_path, overrides, sweeping=True)  # a sweep goes on
    assert json.loads((tmp_path / runfiles.METRICS).read_text())["status"] == jobstate.INVALID
    assert "invalid configuration: falsify.spec = 'G(' is invalid: is not a formula" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stopped:  # a single run stops with exit status 2
        entry.run_job(config.compose(overrides), tmp_path / "single", overrides, sweeping=False)
    assert stopped.value.code == 2
