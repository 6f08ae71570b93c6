"""Axis labels of a sweep's figures: a metric or a swept key as words with its unit.

Metric names (``max_abs_e2_final``) become their descriptions
(:func:`flexlab.report.run_report.describe_metric`) with the unit of the
signal they measure; swept keys keep their name and get a unit where it is
known (plant parameters, time constants, frequencies).  The units come from
the loop itself: one finished job's ``config.yaml`` is read back and its loop
built (symbolic, no compilation), so an arm's or the ESO's signals get their
own units, not the paper plant's.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Iterable

from flexlab.config.readback import read_config
from flexlab.report.run_report import describe_metric
from flexlab.sim import build_closed_loop

# Swept keys whose unit does not depend on the plant.
KEY_UNITS = {"sim.T": "s", "sim.dt": "s", "sim.chunk_s": "s", "metrics.final_window_s": "s",
             "controller.tau2": "s", "controller.tau3": "s", "controller.tau4": "s",
             "controller.omega0": "rad/s", "controller.omegac": "rad/s", "reference.omega": "rad/s"}
# Metrics of a Monte Carlo job (a sweep over such jobs ranks them).
COUNTS = {"runs": "simulations in the job", "bounded": "runs that stayed bounded",
          "diverged": "runs that diverged", "failed": "runs the solver gave up on",
          "fraction_bounded": "fraction of runs bounded (0–1)",
          "max_abs_s1_final_worst_bounded": "worst final-window max |s1| of a bounded run [rad]"}
_SIGNAL = re.compile(r"^(?:max_abs|rms)_(?P<name>.+?)_final$")


def loop_units(job_dirs: Iterable[Path]) -> dict[str, str]:
    """Signal and plant-parameter name -> unit, from the first job folder whose config builds a loop ({} if none)."""
    for folder in job_dirs:
        config = Path(folder) / "config.yaml"
        if not config.exists():
            continue
        try:
            loop = build_closed_loop(read_config(config))
        except Exception:  # noqa: BLE001 - a job this code cannot read back: try the next one
            continue
        layout = loop.layout
        units = {s.name: s.unit for s in (*layout.states, *layout.input_signals, *layout.output_signals)}
        units |= {pair.error: pair.unit for pair in layout.estimates}
        units |= {f"s1{name[1:]}": signal.unit for name, signal in zip(layout.outputs, layout.output_signals)}
        units |= {f"plant.{k}": v for k, v in loop.system.plant.param_units.items()}
        return {k: v for k, v in units.items() if v}
    return {}


def metric_label(key: str, units: dict[str, str]) -> str:
    """``max_abs_e2_final`` -> 'max |e2| over the final window [rad/s]'; the key itself if nothing is known."""
    if key in COUNTS:
        return COUNTS[key]
    if key.startswith("fraction_bounded_r"):
        return f"fraction of runs bounded at radius {key[len('fraction_bounded_r'):]} (0–1)"
    text = describe_metric(key) or key
    if "[" in text:
        return text
    match = _SIGNAL.match(key)
    unit = units.get(match.group("name")) if match else None
    return f"{text} [{unit}]" if unit else text


def key_label(key: str, units: dict[str, str]) -> str:
    """A swept key with its unit where known: ``plant.K`` -> 'plant.K [N m/rad]'."""
    unit = KEY_UNITS.get(key) or units.get(key)
    return f"{key} [{unit}]" if unit else key
