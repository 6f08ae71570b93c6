"""The accuracy floor: what it is estimated from, how it shows, and that it keeps P7 from ranking noise."""

from __future__ import annotations

import math

import pytest

from flexlab.claims import floor as accuracy
from flexlab.claims.claim import Verdict
from flexlab.claims.comparison import p7_superiority
from flexlab.config.schema import SimConfig
from tests.support.configs import paper_config

SIM = SimConfig(integrator="bdf", rtol=1e-7, atol=1e-9)
SECOND = SimConfig(integrator="bdf", rtol=1e-9, atol=1e-11)


def test_the_floor_is_ten_times_the_cross_check_difference_and_never_below_the_second_run():
    assert accuracy.tolerance_floor(SIM) == pytest.approx(10 * (1e-7 + 1e-9))
    assert accuracy.crosscheck_floor(5.6e-8, 3.5e-8, SECOND) == pytest.approx(2.1e-7)
    assert accuracy.crosscheck_floor(0.1, 0.1, SECOND) == accuracy.tolerance_floor(SECOND)
    assert accuracy.crosscheck_floor(0.1, None, SECOND) == accuracy.tolerance_floor(SECOND)


def test_a_value_below_its_floor_is_any_number_under_it():
    assert accuracy.shown(5.6e-8, 2.1e-7, lambda v: f"{v:.2g}") == "< 2.1e-07"
    assert accuracy.shown(0.05, 2.1e-7, lambda v: f"{v:.2g}") == "0.05"
    assert accuracy.compare(5.6e-8, 9e-8, 2e-7, 2e-7) == "tie"  # both under the floor: not told apart
    assert accuracy.compare(5.6e-8, 0.06, 2e-7, 1e-6) == "a"  # under its floor, which is below the other
    assert accuracy.compare(5.6e-8, 1.5e-7, 2e-7, 1e-8) == "tie"  # the other is resolved but under a's floor
    assert accuracy.compare(0.2, 0.1, 1e-6, 1e-6) == "b" and accuracy.compare(math.nan, 1.0, None, None) == "b"


def test_p7_decided_by_two_numbers_below_the_floor_is_inconclusive():
    ours = {"max_abs_s1_final": 9e-8, "rms_s1_final": 4e-8, "max_abs_u": 10.0, "control_energy": 1.0}
    theirs = {"max_abs_s1_final": 5.6e-8, "rms_s1_final": 3.3e-8, "max_abs_u": 100.0, "control_energy": 9.0}
    metrics = {"ours": ours, "theirs": theirs}
    assert p7_superiority("ours", metrics)[0].verdict is Verdict.FAILS  # digits of integrator error, ranked
    floors = {label: dict.fromkeys(accuracy.FLOORED, 2e-7) for label in metrics}
    claim = p7_superiority("ours", metrics, floors)[0]
    assert claim.verdict is Verdict.INCONCLUSIVE and "< 2e-07" in claim.detail and "below the integrator's floor" in claim.detail
    resolved = {"ours": {**ours, "max_abs_s1_final": 0.05, "rms_s1_final": 0.03}, "theirs": theirs}
    assert p7_superiority("ours", resolved, floors)[0].verdict is Verdict.FAILS  # 0.05 is resolved and larger


@pytest.mark.slow
def test_the_floor_covers_bdfs_error_on_the_tuned_backstepping_case():
    """Backstepping on the true state at gains tuned under 155 N m: BDF at rtol 1e-7 reports a final-window max
    |s1| 60 % above the value CVODES gives at rtol 1e-12 (an independent route); the cross-check's floor must
    cover that error and show the number as `< floor`."""
    from flexlab.jobs.compare.comparison import outcome_floors
    from flexlab.jobs.run import simulate

    gains = ["controller=backstepping", "controller.feedback=state", "controller.k1=1.34", "controller.k2=3.63",
             "controller.k3=1.851", "controller.k4=1.309", "run.figures=false"]
    fast = simulate.execute(paper_config(*gains, "sim.integrator=bdf", "sim.rtol=1e-7", "sim.atol=1e-9",
                                         "sim.crosscheck=bdf"))
    exact = simulate.execute(paper_config(*gains, "sim.integrator=cvodes", "sim.rtol=1e-12", "sim.atol=1e-14"))
    a, b = fast.metrics["max_abs_s1_final"], exact.metrics["max_abs_s1_final"]
    assert abs(a - b) > 0.3 * b  # the case: the fast run's number is mostly integrator error
    floor = outcome_floors(fast)["max_abs_s1_final"]
    assert floor > abs(a - b) and accuracy.below(a, floor) and b < floor
    assert floor < accuracy.tolerance_floor(fast.cfg.sim)  # the cross-check is the sharper estimate
