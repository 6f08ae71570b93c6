"""A tuning search's progress on stderr: trials done of the total, the best so far, the time left.

Optuna's own logging is off (a line per trial, in Optuna's words); this callback says instead, after a
trial, ``flexlab: tuning <what>: trial 7/30 done, best 0.0123 (trial 4), about 40 s left`` — at most one
line a second, and always after the last trial.  The best is the one the search would choose now (its
``choose`` over the trials' rows); the time left is the mean time of this session's trials times the
trials to go.  Off with ``run.progress=false``.
"""

from __future__ import annotations

import time
from typing import Callable

from flexlab.jobs.phases import AFTER_S, announce, duration

ROW_ATTR = "row"  # the trial's row, as the search stores it on the trial


def reporter(what: str, total: int, choose: Callable[[list[dict]], dict | None], enabled: bool = True):
    """An Optuna callback ``(study, trial)`` printing the search's progress (see the module's docstring)."""
    start = time.perf_counter()
    state = {"last": start, "session": 0}

    def callback(study, trial) -> None:
        state["session"] += 1
        rows = [t.user_attrs[ROW_ATTR] for t in study.trials if ROW_ATTR in t.user_attrs]
        now = time.perf_counter()
        if not enabled or (now - state["last"] < AFTER_S and len(rows) < total):
            return
        state["last"] = now
        best = choose(rows)
        found = f"best {best['objective']:.4g} (trial {best['trial']})" if best else "no feasible trial yet"
        left = total - len(rows)
        eta = f", about {duration(left * (now - start) / state['session'])} left" if left > 0 else ""
        announce(f"tuning {what}: trial {min(len(rows), total)}/{total} done, {found}{eta}")

    return callback
