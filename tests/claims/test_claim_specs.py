"""Claims as formulas: P3-P5's robustness agrees in sign with the verdict (fresh runs of every kind of loop,
every committed report), equals the check's own number, and a divergence makes it negative; the user's
``specs``: refused before the run when they do not fit the loop, judged and reported after it."""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from flexlab.jobs.run import simulate as pipeline
from flexlab.runs import runfiles
from flexlab.claims import Verdict
from flexlab.claims.formulas import stop_margin
from flexlab.claims.run_claims import grouped_signals, judge_boundedness, judge_tracking
from flexlab.runs.runfiles import RunFolder
from flexlab.sim.result import Status

from tests.sim.test_divergence import ALL_TAU_FAST
from tests.support import ROOT
from tests.support.cli import run_flexlab
from tests.support.configs import paper_config

TRAJECTORY_CLAIMS = ("P3", "P4", "P5")
RUNS = {"paper": [], "eso": ["controller=eso"], "backstepping": ["controller=backstepping"],
        "twolink": ["+experiment=twolink"], "diverged": list(ALL_TAU_FAST),
        "below_bound": ["sim.divergence_bound=2.0"]}  # diverges with every sup below the P3 bounds


def disagreement(claim: dict) -> str | None:
    """Why a claim's recorded robustness does not agree with its verdict (None: it agrees).

    holds: robustness >= 0 (the checks are non-strict: <= the bound); fails: < 0, or null for -inf
    (a state no longer finite) with the note saying so; inconclusive: any number, with the note giving
    the reason the sign does not decide it; not applicable: no robustness.
    """
    verdict, rho, spec = claim["verdict"], claim.get("robustness"), claim.get("spec")
    if verdict == "not applicable":
        return None if spec is None else "a claim that does not apply has a formula"
    if spec is None:
        return "no formula recorded"
    if rho != spec.get("robustness"):
        return "the claim's robustness is not its formula's"
    if verdict == "holds" and not (rho is not None and rho >= 0):
        return f"holds with robustness {rho}"
    minus_infinity = rho is None and spec.get("note", "").startswith("-inf")
    if verdict == "fails" and not (rho is not None and rho < 0 or minus_infinity):
        return f"fails with robustness {rho}"
    if verdict == "inconclusive" and not spec.get("note"):
        return "inconclusive without the reason its sign does not decide it"
    return None


@functools.lru_cache(maxsize=None)
def outcome(name: str):
    """A fresh run of each kind (one per module): the paper's loop, the ESO, state feedback, the arm, diverged."""
    from flexlab.config import compose, to_typed

    overrides = RUNS[name]
    experiment = [] if any(o.startswith("+experiment") for o in overrides) else ["+experiment=paper"]
    return pipeline.execute(to_typed(compose([*experiment, *overrides])))


COMPLETE, DIVERGED = ["paper", "eso", "backstepping", "twolink"], ["diverged", "below_bound"]


def _claims(run) -> dict[str, dict]:
    """The claims as claims.json holds them (through the JSON writer: inf and NaN become null)."""
    return {c["id"]: c for c in json.loads(json.dumps(runfiles.jsonable([c.to_dict() for c in run.claims])))}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(RUNS))
def test_robustness_agrees_with_every_verdict_on_fresh_runs(name):
    claims = _claims(outcome(name))
    for cid in TRAJECTORY_CLAIMS:
        assert disagreement(claims[cid]) is None, (name, cid, claims[cid]["verdict"], claims[cid].get("spec"))
    for cid in ("P1", "P2a", "P2b", "P2c"):
        assert "robustness" not in claims[cid]  # about the design, not a trajectory


@pytest.mark.parametrize("name", COMPLETE)
def test_robustness_is_the_checks_own_number(name):
    """On a run that reached T: tol - max|s1|, eps - max|e|, 1 - max sup/B exactly (the same floats), and
    each P3 group's raw B_g - sup over its members."""
    run = outcome(name)
    assert run.result.status is Status.OK
    claims = {c.id: c for c in run.claims}
    cfg = run.cfg
    assert claims["P4"].robustness == cfg.claims.tracking_tol - claims["P4"].value
    assert claims["P3"].robustness == 1 - claims["P3"].value
    if claims["P5"].verdict is not Verdict.NOT_APPLICABLE:
        assert claims["P5"].robustness == cfg.claims.estimation_tol - claims["P5"].value
    sups, bounds = claims["P3"].evidence["sup"], cfg.claims.signal_bounds
    for group, members in claims["P3"].evidence["groups"].items():
        raw = claims["P3"].spec["parts"][group]["robustness"]
        assert raw == min(bounds[group] - sups[m] for m in members), group
    if name == "twolink":  # one part per joint, the claim is the worst
        parts = claims["P4"].spec["parts"]
        assert set(parts) == {"y_1", "y_2"}
        assert claims["P4"].robustness == min(p["robustness"] for p in parts.values())


@pytest.mark.parametrize("name", DIVERGED)
def test_a_diverged_run_has_negative_robustness_from_its_crossing(name):
    run = outcome(name)
    assert run.result.status is Status.DIVERGED
    crossed = run.result.crossing
    k = run.result.state_names.index(crossed.signal)  # the crossing is the run's last sample of that state
    assert crossed.value == run.result.states[-1][k] and abs(crossed.value) > crossed.bound
    margin = stop_margin(run.result)
    assert margin == 1 - abs(crossed.value) / crossed.bound < 0
    claims = {c.id: c for c in run.claims}
    for cid in TRAJECTORY_CLAIMS:
        assert claims[cid].verdict is Verdict.FAILS and claims[cid].robustness < 0, cid
    assert claims["P3"].robustness <= margin
    if name == "below_bound":  # every sup within its P3 bound: only the crossing makes it negative
        assert all(r < 1 for r in claims["P3"].evidence["sup_over_bound"].values())
        assert claims["P3"].robustness == margin and "divergence crossing" in claims["P3"].spec["note"]


def test_the_crossing_rule_on_made_up_stops(paper_outcome):
    """A non-finite crossing (not kept) gives -inf, written as null with the note; a run that did not
    diverge is not capped; a solver failure within bounds is inconclusive with its robustness > 0."""
    result = paper_outcome.result
    stopped = dataclasses.replace(result, status=Status.DIVERGED, t_stop=5.0)
    assert stop_margin(result) == math.inf
    assert stop_margin(stopped) == -math.inf  # a divergence that names no crossing: the state was not finite
    claim = judge_tracking(paper_outcome.cfg, stopped, paper_outcome.metrics, paper_outcome.loop.layout)
    record = claim.to_dict()
    assert record["verdict"] == "fails" and record["robustness"] is None
    assert record["spec"]["note"].startswith("-inf")
    assert disagreement(json.loads(json.dumps(runfiles.jsonable(record)))) is None
    failed = dataclasses.replace(result, status=Status.FAILED, t_stop=20.0, message="CV_TOO_MUCH_WORK")
    p3 = judge_boundedness(paper_outcome.cfg, failed, paper_outcome.loop.layout)
    assert p3.verdict is Verdict.INCONCLUSIVE and p3.robustness > 0 and "CV_TOO_MUCH_WORK" in p3.spec["note"]


def test_P3_groups_are_the_claims_groups(paper_outcome):
    layout, result = paper_outcome.loop.layout, paper_outcome.result
    spec = {c.id: c for c in paper_outcome.claims}["P3"].spec
    groups = grouped_signals(result, layout)
    assert set(spec["parts"]) == set(groups)
    assert all(f"abs({m})" in spec["formula"] for members in groups.values() for m in members)
    assert spec["dt"] == paper_outcome.cfg.sim.dt


def _committed_claims():
    for path in sorted((ROOT / "reports").glob("**/claims.json")):
        data = runfiles.read_json(path)
        claims = data.get("claims", data) if isinstance(data, dict) else data
        claims = list(claims.values()) if isinstance(claims, dict) else claims
        yield path, claims


def test_committed_reports_agree_in_sign():
    """Every claim of a committed report that carries robustness agrees with its verdict (the reports
    are regenerated to carry it; one that does not yet carries none)."""
    found = list(_committed_claims())
    assert found, "no committed claims.json under reports/"
    for path, claims in found:
        for claim in claims:
            if "robustness" in claim:
                assert disagreement(claim) is None, (str(path.relative_to(ROOT)), claim["id"])


# -- the user's specs ----------------------------------------------------------------------------------------

@pytest.mark.slow
def test_a_spec_over_an_unknown_signal_is_one_line_and_exit_2_before_the_run(tmp_path):
    proc = run_flexlab("+experiment=paper", '+specs.p4="always[15,20] (abs(sl) <= 0.05)"', "run.figures=false",
                       run_dir=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "specs.p4" in lines[0]
    assert "unknown signal 'sl' at column 20; signals: x1, x2" in lines[0]
    assert not RunFolder(tmp_path).timeseries.exists()  # nothing simulated


@pytest.mark.slow
def test_a_malformed_spec_is_one_line_and_exit_2(tmp_path):
    proc = run_flexlab("+experiment=paper", '+specs.p4="always[15,20] (abs(s1) <= 0.05"', run_dir=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip() == ("flexlab: invalid configuration: specs.p4 = 'always[15,20] (abs(s1) <= 0.05' is "
                                   "invalid: expected ')', found end of formula at column 31")


@pytest.mark.slow
def test_specs_are_judged_recorded_and_reported(tmp_path):
    proc = run_flexlab("+experiment=paper", "run.figures=false", '+specs.track="always[15,20] (abs(s1) <= 0.05)"',
                       '+specs.effort="always (abs(u) <= 20)"', run_dir=tmp_path)
    assert proc.returncode == 0, proc.stderr
    run = RunFolder(tmp_path)
    claims = {c["id"]: c for c in runfiles.read_json(run.claims)}
    frame = __import__("pandas").read_parquet(run.timeseries)
    s1, u = frame["s1"].to_numpy(), frame["u"].to_numpy()
    track, effort = claims["spec:track"], claims["spec:effort"]
    assert track["robustness"] == 0.05 - np.abs(s1[1500:]).max() and track["verdict"] == "fails"
    assert effort["robustness"] == 20 - np.abs(u).max() and effort["verdict"] == "holds"
    assert disagreement(track) is None and disagreement(effort) is None
    report = run.report.read_text()
    assert "| spec:track | **fails** |" in report and "| spec:effort | holds |" in report


@pytest.mark.slow
def test_a_spec_on_a_run_that_stopped_early(tmp_path):
    """A formula that reads past the stop is inconclusive (its robustness on the samples there is kept);
    one that reads only samples the run has is decided by its sign."""
    cfg = dataclasses.replace(paper_config(*ALL_TAU_FAST), specs={"late": "always[15, 20] (abs(s1) <= 0.05)",
                                                                   "early": "x1 <= 10"})
    outcome = pipeline.execute(cfg)
    claims = {c.id: c for c in outcome.claims}
    assert outcome.result.status is Status.DIVERGED
    late, early = claims["spec:late"], claims["spec:early"]
    assert late.verdict is Verdict.INCONCLUSIVE and "diverged" in late.spec["note"]
    assert late.robustness is None and "empty" in late.spec["note"]  # +inf: its window lies after the stop
    assert early.verdict is Verdict.HOLDS and early.robustness == 10 - outcome.result.signals["x1"][0]


def test_a_specs_verdict_is_its_sign():
    """> 0 holds, < 0 fails, exactly 0 is on the boundary (inconclusive); windows past T are cut and said so."""
    from flexlab.claims.user_specs import judge_spec
    from flexlab.sim.result import SimResult
    from flexlab.specs import compile_spec

    t = np.arange(11) * 1.0
    result = SimResult(t=t, states=np.zeros((11, 0)), state_names=[], signals={"x": np.sin(t)}, status=Status.OK)
    judged = {text: judge_spec("a", compile_spec(text, ["x"], 1.0), result) for text in
              ("always (x <= 1)", "eventually[2, 3] (x >= 1)", "x <= 0", "always[0, 30] (x <= 2)")}
    assert [c.verdict for c in judged.values()] == [Verdict.HOLDS, Verdict.FAILS, Verdict.INCONCLUSIVE, Verdict.HOLDS]
    assert judged["always (x <= 1)"].robustness == 1 - np.sin(t).max()
    assert judged["eventually[2, 3] (x >= 1)"].robustness == max(np.sin(2.0), np.sin(3.0)) - 1
    assert "cut at the run's end" in judged["always[0, 30] (x <= 2)"].detail
    assert all(disagreement(c.to_dict()) is None for c in judged.values())
    assert "on the boundary" in judged["x <= 0"].spec["note"]
