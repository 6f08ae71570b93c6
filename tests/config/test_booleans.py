"""A bool key takes only true or false: integers and yes/no/on/off are refused at composition, naming the key."""

from __future__ import annotations

import pytest

from flexlab.config.errors import one_line
from tests.support.configs import paper_config


@pytest.mark.parametrize("override, key", [("run.figures=2", "run.figures"), ("run.publish=yes", "run.publish"),
                                           ("run.resume=0", "run.resume"), ("run.figures=on", "run.figures"),
                                           ("scenario=sampled scenario.delay=2", "scenario.delay")])
def test_a_non_boolean_for_a_bool_key_is_refused(override, key):
    with pytest.raises(Exception) as err:
        paper_config(*override.split())
    line = one_line(err.value)
    assert line is not None and line.startswith(key) and "must be true or false" in line


def test_true_and_false_are_booleans():
    cfg = paper_config("run.figures=false", "run.resume=true", "scenario=sampled", "scenario.delay=true")
    assert cfg.run.figures is False and cfg.run.resume is True and cfg.scenario.delay is True
