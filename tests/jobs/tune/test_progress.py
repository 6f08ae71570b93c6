"""A tuning search's progress line: trials done of the total, the best feasible trial so far, the time left."""

from __future__ import annotations

from types import SimpleNamespace

from flexlab.jobs.tune import progress
from flexlab.jobs.tune.search import choose


def _trial(number, objective, feasible):
    row = {"trial": number, "objective": objective, "feasible": feasible, "max_abs_u": 1.0}
    return SimpleNamespace(number=number, user_attrs={progress.ROW_ATTR: row})


def test_a_search_says_trials_done_the_best_feasible_so_far_and_the_time_left(monkeypatch, capsys):
    monkeypatch.setattr(progress, "AFTER_S", 0.0)
    report = progress.reporter("eso", 4, choose)
    study = SimpleNamespace(trials=[_trial(0, 0.5, True), _trial(1, 0.1, False)])
    report(study, study.trials[-1])
    line = capsys.readouterr().err
    assert line.startswith("flexlab: tuning eso: trial 2/4 done, best 0.5 (trial 0), about ") and line.endswith(" left\n")
    study.trials += [_trial(2, 0.2, True), _trial(3, 0.3, True)]
    report(study, study.trials[-1])
    assert capsys.readouterr().err == "flexlab: tuning eso: trial 4/4 done, best 0.2 (trial 2)\n"


def test_a_search_with_no_feasible_trial_says_so(monkeypatch, capsys):
    monkeypatch.setattr(progress, "AFTER_S", 0.0)
    study = SimpleNamespace(trials=[_trial(0, 0.5, False)])
    progress.reporter("eso", 1, choose)(study, study.trials[0])
    assert capsys.readouterr().err == "flexlab: tuning eso: trial 1/1 done, no feasible trial yet\n"
