"""The semiglobal job: per radius, gains no inner search falsified, or every setting's counterexample."""

from __future__ import annotations

import shlex

import pytest

from flexlab import config
from flexlab.jobs.falsify import replay
from flexlab.jobs.falsify.search import Robustness
from flexlab.jobs.run import simulate
from flexlab.jobs.semiglobal import report, search
from flexlab.registry.rules import ConfigError

TINY = ["+experiment=semiglobal", "sim.T=2", "metrics.final_window_s=1", "run.publish_dir=null",
        "semiglobal.outer_trials=3", "semiglobal.budget=8", "semiglobal.batch=4", "semiglobal.radii=[0.2,2.0]"]


def typed(*overrides):
    return config.to_typed(config.compose([*TINY, *overrides]))


@pytest.mark.parametrize("override, key", [("semiglobal.radii=[]", "semiglobal.radii"),
                                           ("semiglobal.method=annealing", "semiglobal.method"),
                                           ("semiglobal.budget=0", "semiglobal.budget"),
                                           ("semiglobal.spec='always[0,2] (abs(s1) <= '", "semiglobal.spec")])
def test_bad_input_is_refused(override, key):
    with pytest.raises(ConfigError) as err:
        typed(override)
    assert err.value.key == key


@pytest.mark.slow
def test_gains_are_found_for_the_small_box_and_the_large_ones_counterexample_replays():
    """r = 0.2 is bounded for the paper's gains (trial 0 runs them); from r = 2 every setting tried diverges,
    and the best setting's least-robust start, rerun from the report's command, has that robustness."""
    result = search.run(typed())
    small, large = result.radii
    assert small.found and small.best.value > 0 and not any(t.falsified for t in small.trials[:1])
    assert not large.found and all(t.falsified for t in large.trials)
    assert result.largest_found == 0.2
    assert small.trials[0].gains == {"c1": 4.5, "c2": 3.5, "c3": 2.5, "c4": 9.0, "tau3": 3.0, "tau4": 2.0}
    args = shlex.split(report.command(TINY, large))[3:]
    cfg = config.to_typed(config.compose(args))
    outcome = simulate.execute(cfg)
    assert replay.agrees(Robustness(cfg, outcome.loop, "P3").of([outcome.result])[0], large.best.value)
