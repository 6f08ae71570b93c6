"""Long work says what it is doing on stderr; short work says nothing more than before."""

from __future__ import annotations

import time

import flexlab
from flexlab.jobs import phases
from tests.support.results import SHORT


def test_a_phase_speaks_only_once_it_has_lasted_long_enough(capsys):
    with phases.phase("quick", after=0.5):
        pass
    with phases.phase("slow", after=0.05):
        time.sleep(0.3)
    with phases.phase("silenced", enabled=False, after=0.05):
        time.sleep(0.3)
    time.sleep(0.1)
    captured = capsys.readouterr()
    assert captured.err == "flexlab: slow ...\n" and captured.out == ""


def test_a_run_names_each_phase_it_is_in(monkeypatch, capsys):
    monkeypatch.setattr(phases, "AFTER_S", 0.0)  # every phase speaks
    flexlab.run(SHORT)
    assert capsys.readouterr().err.splitlines() == [
        "flexlab: building and compiling the closed loop ...", "flexlab: simulating 2 s (cvodes) ...",
        "flexlab: judging the claims ..."]
    flexlab.run([*SHORT, "run.progress=false"])
    assert capsys.readouterr().err == ""


def test_a_comparison_across_scenarios_names_the_scenario_it_is_on(monkeypatch, capsys):
    from flexlab.jobs.compare import comparison, scenarios
    from flexlab.config import compose, to_typed
    from tests.support.configs import paper_config

    cfg = to_typed(compose(["+experiment=baselines"]))
    configs = {s: {"nn_dsc": paper_config(f"scenario={s}"), "eso": paper_config(f"scenario={s}", "controller=eso")}
               for s in ("nominal", "noise")}
    monkeypatch.setattr(comparison, "run", lambda settings, variants: None)  # the lines, not the simulations
    scenarios.run(cfg.comparison, configs)
    assert capsys.readouterr().err.splitlines() == ["flexlab: scenario nominal (1/2): comparing nn_dsc, eso",
                                                    "flexlab: scenario noise (2/2): comparing nn_dsc, eso"]
