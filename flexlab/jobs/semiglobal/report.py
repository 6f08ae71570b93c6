"""What a semiglobal job writes: per radius its verdict, best gains and their least robustness, every trial.

``trials.csv``: one row per (radius, gain setting).  ``report.md``: the verdict per radius, the largest
radius with gains found, the gains as overrides (and as a controller option, ``gains/semiglobal_r<r>.yaml``),
and for a radius where every setting was falsified the best setting's counterexample as a command.
"""

from __future__ import annotations

import shlex
from typing import Sequence

import pandas as pd

from flexlab.config.schema import FlexlabConfig
from flexlab.jobs.falsify.space import number
from flexlab.jobs.semiglobal.search import Radius, Result
from flexlab.report.markdown import table as md_table
from flexlab.report.run_report import config_yaml, configuration_section
from flexlab.runs import runfiles

TRIALS = runfiles.TRIALS
_DROPPED = ("semiglobal", "hydra", "run.name", "run.publish", "run.publish_dir")


def gain_overrides(gains: dict[str, float]) -> list[str]:
    """Gains as the overrides that set them."""
    return [f"controller.{k}={number(v)}" for k, v in gains.items()]


def command(job_overrides: Sequence[str], radius: Radius) -> str:
    """The one line that reruns the best setting's least-robust start as a single run."""
    best = radius.best
    own = {o.lstrip("+").split("=", 1)[0] for o in [*gain_overrides(best.gains), *best.point]}
    kept = [o for o in job_overrides if not o.lstrip("+~").split("=", 1)[0].startswith(_DROPPED)
            and o.lstrip("+").split("=", 1)[0] not in own]
    args = [*kept, "semiglobal=null", *gain_overrides(best.gains), *best.point]
    return "python -m flexlab " + " ".join(shlex.quote(a) for a in args)


def option(cfg: FlexlabConfig, gains: dict[str, float]) -> str:
    """The gains as a controller option on top of the job's (conf/controller/<name>.yaml)."""
    lines = ["defaults:", f"  - {cfg.controller.name}", "  - _self_"]
    return "\n".join([*lines, *(f"{k}: {number(v)}" for k, v in gains.items())]) + "\n"


def write(cfg: FlexlabConfig, result: Result, run: runfiles.RunFolder, overrides: Sequence[str] = ()) -> None:
    """Write the trials table, the gains found as options, metrics, config and report into ``run``."""
    rows = [{"radius": r.radius, "trial": n, **{f"gain_{k}": v for k, v in t.gains.items()}, "least_rho": t.value,
             "falsified": t.falsified, "simulations": t.simulations}
            for r in result.radii for n, t in enumerate(r.trials)]
    runfiles.write_csv(run.root / TRIALS, pd.DataFrame(rows))
    for r in result.radii:
        if r.found:
            runfiles.write_text(run.root / runfiles.GAINS / f"semiglobal_r{r.radius:g}.yaml", option(cfg, r.best.gains))
    runfiles.write_json(run.metrics, {"status": "ok", "message": "", "simulations": result.simulations,
                                      "largest_radius_with_gains": result.largest_found,
                                      "per_radius": [{"radius": r.radius, "found": r.found, "least_rho": r.best.value,
                                                      "gains": r.best.gains} for r in result.radii]})
    runfiles.write_json(run.claims, [])
    runfiles.write_text(run.config, config_yaml(cfg))
    runfiles.write_text(run.report, report(cfg, result, overrides))


def report(cfg: FlexlabConfig, result: Result, overrides: Sequence[str]) -> str:
    """The semiglobal report: the gains' ranges, the verdict per radius, the gains or the counterexample."""
    sg = cfg.semiglobal
    n_in = sg.budget
    lines = [f"# flexlab semiglobal: {cfg.run.name}", "",
             f"`{cfg.controller.name}` on `{cfg.plant.name}`, T = {cfg.sim.T:g} s. For each radius r an outer TPE "
             f"search tries {sg.outer_trials} settings of the gains {', '.join(result.gains)} (ranges below), and for "
             f"each setting an inner `{sg.method}` search of at most {n_in} simulations minimises the robustness of "
             f"{result.spec} over the box |x(0) − start|∞ ≤ r. A setting's value is the least robustness the inner "
             "search found: an upper estimate of the true minimum over the box, so a positive value is evidence that "
             "the gains hold on that box, not a proof.", "",
             f"Spec: `{result.formula}`", "",
             md_table(["gain", "low", "high", "log"], [(k, f"{r.low:g}", f"{r.high:g}", r.log)
                                                       for k, r in result.gains.items()]),
             "", "## Verdict per radius", ""]
    rows = []
    for r in result.radii:
        verdict = (f"gains found that no search of {n_in} simulations falsified" if r.found
                   else "every gain setting tried was falsified")
        falsified = sum(t.falsified for t in r.trials)
        rows.append((f"{r.radius:g}", verdict, f"{r.best.value:.4g}", f"{falsified}/{len(r.trials)}",
                     " ".join(gain_overrides(r.best.gains))))
    lines += [md_table(["radius", "verdict", "best least robustness", "settings falsified", "best gains"], rows)]
    largest = result.largest_found
    lines += ["", f"Largest radius with gains found: **{largest:g}**." if largest is not None else
              "No radius had gains that the inner search did not falsify."]
    for r in result.radii:
        if r.found:
            lines += ["", f"r = {r.radius:g}: the gains as a controller option, `gains/semiglobal_r{r.radius:g}.yaml` "
                      f"(copy it to conf/controller/ and run with `controller=semiglobal_r{r.radius:g}`)."]
        else:
            lines += ["", f"r = {r.radius:g}: the best setting's least-robust start, as a single run:", "", "```",
                      command(overrides, r), "```"]
    lines += ["", f"Every trial is a row of `{TRIALS}`. {result.simulations} simulations in {result.wall_s:.1f} s.",
              "", configuration_section(cfg, overrides)]
    return "\n".join(lines)
