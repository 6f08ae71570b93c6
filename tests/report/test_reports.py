"""What the reports say about runs that are not bounded: a sweep lists its complete jobs whose P3 fails, with
why; a Monte Carlo job says which bound each unbounded run left; table cells escape '|' exactly once."""

from __future__ import annotations

import dataclasses

import pandas as pd
import pytest

import flexlab
from flexlab import config
from flexlab.jobs.montecarlo import runner, summary as mc_summary
from flexlab.jobs.run import simulate
from flexlab.jobs.sweep.report import write_sweep_report
from flexlab.report.markdown import table
from flexlab.runs import runfiles

SHORT = ["+experiment=paper", "sim.T=2", "metrics.final_window_s=1", "run.figures=false"]
JOBS = [["controller.c1=4.5", "claims.signal_bounds.states=50"],     # complete, bounded
        ["controller.c1=4.5", "claims.signal_bounds.states=0.1"],    # complete, a state beyond 0.1: P3 fails
        ["controller.c1=20", "claims.signal_bounds.states=50", "controller.tau3=0.01"]]  # diverges at 1.16 s


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """A sweep folder of three job folders, each as the job would leave it (its overrides in .hydra/)."""
    root = tmp_path_factory.mktemp("p3") / "sweep"
    for num, overrides in enumerate(JOBS):
        folder = root / str(num)
        flexlab.run([*SHORT, *overrides]).write(folder)
        runfiles.write_text(runfiles.RunFolder(folder).hydra_overrides, "".join(f"- {o}\n" for o in overrides))
    write_sweep_report(root)
    return root


@pytest.mark.slow
def test_a_complete_job_whose_P3_fails_is_listed_with_why(sweep):
    claims = {c["id"]: c for c in runfiles.read_json(sweep / "1" / runfiles.CLAIMS)}
    assert runfiles.read_json(sweep / "1" / runfiles.METRICS)["status"] == "ok" and claims["P3"]["verdict"] == "fails"
    text = (sweep / runfiles.REPORT).read_text()
    section = text.split("## Jobs without a complete, bounded run")[1].split("\n## ")[0]
    rows = {line.split("|")[1].strip(): line for line in section.splitlines() if line.startswith("| ")
            and not line.startswith("| job")}
    assert set(rows) == {"1", "2"}  # job 0 is complete and bounded
    assert "ok, P3 fails" in rows["1"] and "sup\\|x1\\| = " in rows["1"] and "> 0.1" in rows["1"]
    assert claims["P3"]["detail"].split(",")[0].replace("|", "\\|") in rows["1"]
    assert "diverged" in rows["2"] and "sim.divergence_bound" in rows["2"]


def test_each_unbounded_monte_carlo_run_says_which_bound_it_left(tmp_path):
    cfg = config.to_typed(config.compose(["+experiment=montecarlo", "sim.T=2", "metrics.final_window_s=1",
                                          "run.publish_dir=null", "montecarlo.samples=2", "montecarlo.radii=[10.0]",
                                          "montecarlo.workers=1"]))
    run = runfiles.RunFolder(tmp_path)
    runner.run_and_write(cfg, tmp_path, progress=False)
    samples = pd.read_parquet(run.samples)
    unbounded = samples[~samples["bounded"]]
    assert len(unbounded) and (unbounded["worst_sup"] > unbounded["worst_bound"]).all()
    section = run.report.read_text().split("## First unbounded runs")[1].split("\n## ")[0]
    for _, row in unbounded.iterrows():
        said = f"{row['worst_group']}: sup\\|{row['worst_signal']}\\| = {row['worst_sup']:.4g} > {row['worst_bound']:g}"
        assert said in section
        # The same signal a single run from this start finds furthest beyond its bound (P3's evidence).
        direct = dataclasses.replace(cfg, montecarlo=None, plant=dataclasses.replace(
            cfg.plant, x0=[row[f"x0_{i}"] for i in range(1, 5)]))
        p3 = next(c for c in simulate.execute(direct).claims if c.id == "P3")
        ratios = p3.evidence["sup_over_bound"]
        assert max(ratios, key=ratios.get) == row["worst_signal"]
        assert cfg.claims.signal_bounds[row["worst_group"]] == row["worst_bound"]


def test_the_bound_is_named_from_the_sup_columns_when_a_table_has_no_per_signal_columns():
    bounds = {"states": 50.0, "estimates": 50.0, "input": 500.0}
    assert mc_summary.exceeded(pd.Series({"sup_x": 60.0, "sup_xhat": 55.0, "sup_u": 100.0}), bounds) == \
        "states: sup = 60 > 50"
    assert mc_summary.exceeded(pd.Series({"sup_x": 1.0, "sup_xhat": 1.0, "sup_u": 900.0}), bounds) == \
        "input: sup = 900 > 500"
    within = mc_summary.exceeded(pd.Series({"sup_x": 1.0, "sup_xhat": 1.0, "sup_u": 1.0}), bounds)
    assert within.startswith("none of states, estimates, input")
    recorded = pd.Series({"worst_group": "filters", "worst_signal": "z2", "worst_sup": 3.0, "worst_bound": 100.0})
    assert mc_summary.exceeded(recorded, bounds) == "none before the stop (closest: filters: sup|z2| = 3 of 100)"


def test_table_cells_and_headers_escape_pipes_once():
    text = table(["max |u| [N m]", "what"], [[1.5, "sup|x1| = 3 > 2"], ["a\\b", None]])
    assert text.splitlines()[0] == "| max \\|u\\| [N m] | what |"
    assert text.splitlines()[2] == "| 1.5 | sup\\|x1\\| = 3 > 2 |"
    assert "\\\\|" not in text and text.splitlines()[3] == "| a\\b | — |"
