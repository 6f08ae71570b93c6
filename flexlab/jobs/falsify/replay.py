"""Counterexamples replayed: a search's least-robust point as a single run, from its one-line command.

The replay's overrides are the job's own, minus its ``falsify`` section (``falsify=null``: a plain
simulation), plus the point's (:meth:`flexlab.jobs.falsify.space.Box.overrides`) and, for a formula, the
formula as the run's spec ``specs.falsify``.  The run is composed, simulated and written as a complete run
folder with its report under the job's ``replays/``; its robustness is measured on its own trajectory.
With ``sim.crosscheck`` the point is simulated again by that integrator at tolerances 100 x tighter, and
the counterexample is *fragile* when the second robustness has the other sign.
"""

from __future__ import annotations

import dataclasses
import math
import re
import shlex
from dataclasses import dataclass
from typing import Sequence

from flexlab.claims.crosscheck import crosscheck_sim
from flexlab.jobs.base import Job
from flexlab.jobs.falsify.robustness import USER_SPEC, Robustness
from flexlab.jobs.falsify.search import Result, Search
from flexlab.jobs.run import simulate
from flexlab.runs import runfiles
from flexlab.sim.integrate import Simulator

REPLAYS = runfiles.REPLAYS
_DROPPED = ("falsify", "hydra", "run.name", "run.publish", "run.publish_dir")


@dataclass
class Replay:
    """A search's least-robust point rerun as a single run: where, by which command, and what it measured."""

    search: Search
    folder: str  # under the job's folder
    overrides: list[str]
    rho: float  # the replay's robustness, on its own trajectory
    crosscheck: str | None = None  # the second integrator (sim.crosscheck)
    rho_crosscheck: float | None = None

    @property
    def command(self) -> str:
        """The one line that reruns the counterexample (shell-quoted)."""
        return "python -m flexlab " + " ".join(shlex.quote(o) for o in self.overrides)

    @property
    def fragile(self) -> bool | None:
        """Does the second integrator's robustness have the other sign (None: not cross-checked)?"""
        if self.rho_crosscheck is None:
            return None
        return (self.rho < 0) != (self.rho_crosscheck < 0)


def _key(override: str) -> str:
    return override.lstrip("+~").split("=", 1)[0]


def label(search: Search, index: int) -> str:
    """The replay's folder and run name: the claim's name (or formula k) and the radius."""
    spec = search.spec if re.fullmatch(r"P\d", search.spec) else f"formula{index}"
    return spec + ("" if search.radius is None else f"_r{search.radius:g}")


def replay_overrides(job_overrides: Sequence[str], search: Search, name: str) -> list[str]:
    """The overrides under which a single run is ``search``'s least-robust point."""
    own = {_key(o) for o in search.overrides}
    kept = [o for o in job_overrides if not _key(o).startswith(_DROPPED) and _key(o) not in own]
    spec = [] if re.fullmatch(r"P\d", search.spec) else [f"+specs.{USER_SPEC}='{search.spec}'"]
    return [*kept, "falsify=null", f"run.name={name}", *search.overrides, *spec]


def chosen(result: Result, limit: int) -> list[Search]:
    """Per (spec, radius), the search that reached the least robustness; at most ``limit`` in all."""
    best: dict[tuple, Search] = {}
    for s in result.searches:
        key = (s.spec, s.radius)
        if key not in best or s.best_rho < best[key].best_rho:
            best[key] = s
    return list(best.values())[:limit]


def run(job: Job, result: Result, prefix: str = "") -> list[Replay]:
    """Replay the chosen searches' points as run folders under ``job.folder / replays`` (named ``prefix`` and
    :func:`label`)."""
    specs = list(dict.fromkeys(s.spec for s in result.searches))
    replays = []
    for search in chosen(result, job.cfg.falsify.replays):
        name = prefix + label(search, specs.index(search.spec))
        overrides = replay_overrides(job.overrides, search, name)
        cfg = job.compose(overrides)
        outcome = simulate.execute(cfg)
        outcome.overrides = list(overrides)
        simulate.write_complete(outcome, job.folder / REPLAYS / name)
        robustness = Robustness(cfg, outcome.loop, search.spec)
        rho = float(robustness.of([outcome.result])[0])
        done = Replay(search, f"{REPLAYS}/{name}", overrides, rho)
        if cfg.sim.crosscheck is not None:
            second = dataclasses.replace(cfg, sim=crosscheck_sim(cfg.sim))
            again = Simulator(outcome.loop, second.sim).run()
            done.crosscheck, done.rho_crosscheck = cfg.sim.crosscheck, float(robustness.of([again])[0])
        replays.append(done)
    return replays


def agrees(a: float, b: float, rtol: float = 1e-9) -> bool:
    """Equal to ``rtol`` relative (both -inf counts as equal: the same non-finite state)."""
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= rtol * max(abs(a), abs(b), 1e-300)
