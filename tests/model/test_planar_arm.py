"""The n-link arm (Spong's model): checks that do not depend on the implementation (docs/model.md §8).

- energy of the passive arm is conserved;
- one link reduces to the paper's plant (right-hand side to machine precision, and the paper run);
- D(q) is symmetric positive definite over the operating box;
- backstepping on the exact model makes V = ½ Σ |z_i|² decay at least as e^(-2 min k t);
- an independent NumPy right-hand side of the 2-link arm, written from its closed-form D, C, g,
  agrees at random states.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from flexlab import config
from flexlab.jobs.run import simulate as pipeline
from flexlab.config import ConfigError
from flexlab.system import plant_model, resolve

from tests.support.cli import run_flexlab
from tests.support.configs import paper_config, single_link

TWOLINK = dict(m=(1.0, 1.0), l=(1.0, 1.0), lc=(0.5, 0.5), I=(1 / 12, 1 / 12), J=(1.0, 1.0), k=(100.0, 100.0), g0=9.81)


def twolink_config(*overrides):
    return config.to_typed(config.compose(["+experiment=twolink", *overrides]))


def numpy_twolink_rhs(x: np.ndarray, u: np.ndarray, p=TWOLINK) -> np.ndarray:
    """The 2-link flexible-joint arm from its textbook closed form, in NumPy (independent of flexlab)."""
    m1, m2 = p["m"]
    l1, _ = p["l"]
    lc1, lc2 = p["lc"]
    I1, I2 = p["I"]
    q, dq, th, dth = x[0::4], x[1::4], x[2::4], x[3::4]
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    D = np.array([[m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + I1 + I2, m2 * (lc2**2 + l1 * lc2 * c2) + I2],
                  [m2 * (lc2**2 + l1 * lc2 * c2) + I2, m2 * lc2**2 + I2]])
    h = -m2 * l1 * lc2 * s2
    C = np.array([[h * dq[1], h * (dq[0] + dq[1])], [-h * dq[0], 0.0]])
    g0 = p["g0"]
    g = np.array([(m1 * lc1 + m2 * l1) * g0 * np.sin(q[0]) + m2 * lc2 * g0 * np.sin(q[0] + q[1]),
                  m2 * lc2 * g0 * np.sin(q[0] + q[1])])
    K, J = np.array(p["k"]), np.array(p["J"])
    ddq = np.linalg.solve(D, K * (th - q) - C @ dq - g)
    ddth = (u - K * (th - q)) / J
    out = np.empty(8)
    out[0::4], out[1::4], out[2::4], out[3::4] = dq, ddq, dth, ddth
    return out


@pytest.fixture(scope="module")
def arm():
    plant = plant_model(twolink_config())
    return plant, plant.params(None, nominal=False)


def test_two_link_rhs_agrees_with_an_independent_numpy_implementation(arm):
    plant, p = arm
    x, u = ca.SX.sym("x", 8), ca.SX.sym("u", 2)
    f = ca.Function("f", [x, u], [plant.rhs(x, u, p)])
    rng = np.random.default_rng(11)
    for _ in range(50):
        X, U = rng.uniform(-3, 3, 8), rng.uniform(-20, 20, 2)
        np.testing.assert_allclose(np.asarray(f(X, U)).ravel(), numpy_twolink_rhs(X, U), rtol=1e-12, atol=1e-11)


def test_inertia_matrix_is_symmetric_positive_definite_on_the_box(arm):
    plant, p = arm
    q = ca.SX.sym("q", 2)
    D = ca.Function("D", [q], [plant.inertia(q, p)])
    grid = np.linspace(-np.pi, np.pi, 61)
    smallest = np.inf
    for q1 in grid[::6]:
        for q2 in grid:
            M = np.asarray(D([q1, q2]))
            assert np.allclose(M, M.T, atol=1e-14)
            smallest = min(smallest, np.linalg.eigvalsh(M).min())
    # λmin over the box is at q2 = 0 (the arm stretched): from the closed-form D(0) = [[8/3, 5/6], [5/6, 1/3]]
    closed_form = np.linalg.eigvalsh(np.array([[8 / 3, 5 / 6], [5 / 6, 1 / 3]])).min()
    assert smallest == pytest.approx(closed_form, rel=1e-12) and smallest == pytest.approx(0.06628, abs=1e-5)


def test_energy_of_the_passive_arm_is_conserved(arm):
    plant, p = arm
    x = ca.SX.sym("x", 8)
    H = ca.Function("H", [x], [plant.energy(x, p)])
    t_out = np.linspace(0.5, 20.0, 40)
    F = ca.integrator("passive", "cvodes", {"x": x, "ode": plant.rhs(x, ca.DM.zeros(2), p)}, 0.0, t_out,
                      {"reltol": 1e-10, "abstol": 1e-12, "max_num_steps": 10**6})
    x0 = np.array([0.5, 0.0, 0.6, 0.0, -0.3, 0.0, -0.2, 0.0])  # q = (0.5, -0.3), θ = (0.6, -0.2)
    X = np.asarray(F(x0=x0)["xf"]).T
    H0 = float(H(x0))
    drift = max(abs(float(H(row)) - H0) for row in X) / abs(H0)
    assert drift < 1e-7
    assert np.ptp(X[:, 0]) > 0.1  # the arm moved: the conservation is not a trivial one


def _one_link(*overrides):
    """A one-link planar arm that is the paper's plant: m lc² + I_c = I = 1, m g0 lc = MgL = 5."""
    lc = 5.0 / 9.81
    return twolink_config("plant.m=[1.0]", "plant.l=[1.0]", f"plant.lc=[{lc!r}]", f"plant.I=[{1.0 - lc**2!r}]",
                          "plant.J=[1.0]", "plant.k=[40.0]", "plant.x0=[0,0,0,0]", "reference=sine",
                          "observer=luenberger", *overrides)


def test_one_link_arm_is_the_paper_plant():
    arm = plant_model(_one_link())
    paper, _, p_paper = single_link()
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u")
    diff = ca.Function("d", [x, u], [arm.rhs(x, u, arm.params(None, nominal=False)) - paper.rhs(x, u, p_paper)])
    rng = np.random.default_rng(5)
    for point in rng.uniform(-4, 4, size=(30, 5)):
        assert np.max(np.abs(np.asarray(diff(point[:4], point[4])))) < 1e-12
    assert arm.state_signal("x1").unit == "rad" and arm.joints == 1


@pytest.mark.slow
def test_one_link_arm_reproduces_the_paper_run(paper_outcome):
    out = pipeline.execute(_one_link("run.figures=false"))
    assert out.metrics["max_abs_s1_final"] == pytest.approx(0.10762, abs=5e-6)
    assert out.metrics["max_abs_s1_final"] == pytest.approx(paper_outcome.metrics["max_abs_s1_final"], rel=1e-6)


@pytest.mark.slow
def test_backstepping_on_the_exact_arm_decays_as_designed():
    """V(t) = ½ Σ |z_i|² <= V(0) e^(-2 min(k) t) along the run; both joints track to < 1e-6."""
    out = pipeline.execute(twolink_config("controller=backstepping", "run.figures=false"))
    assert out.metrics["status"] == "ok"
    s = out.result.signals
    V = 0.5 * sum(s[f"z{i}_{j}"] ** 2 for i in range(1, 5) for j in (1, 2))
    t = out.result.t
    envelope = V[0] * np.exp(-2 * 4.0 * t)
    floor = 1e-16 * V[0]  # where V meets the integrator's floor the inequality is about rounding
    assert np.all(V <= envelope * (1 + 1e-6) + floor)
    assert out.metrics["max_abs_s1_1_final"] < 1e-6 and out.metrics["max_abs_s1_2_final"] < 1e-6


@pytest.mark.slow
def test_metrics_and_claims_are_per_joint_and_in_the_worst_joint():
    out = pipeline.execute(twolink_config("controller=eso_twolink", "run.figures=false"))
    m = out.metrics
    assert m["max_abs_s1_final"] == max(m["max_abs_s1_1_final"], m["max_abs_s1_2_final"])
    assert {"max_abs_ez1_1_final", "max_abs_ez4_2_final"} <= set(m)
    p4 = {c.id: c for c in out.claims}["P4"]
    assert p4.value == m["max_abs_s1_final"]
    assert out.loop.layout.outputs == ("y_1", "y_2") and out.loop.layout.inputs == ("u_1", "u_2")


@pytest.mark.parametrize("override, key", [
    ("controller.c1=[4.5,3.5,2.5]", "controller.c1"),
    ("observer.L=[[12.0,40.0,-6.0,-32.0]]", "observer.L"),
    ("plant.x0=[0,0,0,0]", "plant.x0"),
    ("reference.amplitude=[1.0,0.5,0.2]", "reference.amplitude"),
    ("plant.m=[1.0,-1.0]", "plant.m"), ("plant.l=[1.0,0.0]", "plant.l"), ("plant.I=[0.1,0.0]", "plant.I"),
    ("plant.k=[100.0,0.0]", "plant.k"), ("plant.lc=[0.5,1.5]", "plant.lc"), ("plant.m=[1.0]", "plant.l"),
])
def test_bad_per_joint_input_names_the_key(override, key):
    with pytest.raises(ConfigError) as err:
        resolve(twolink_config(override))
    assert err.value.key == key


@pytest.mark.slow
def test_bad_per_joint_input_exits_2_in_one_line(tmp_path):
    done = run_flexlab("+experiment=twolink", "plant.lc=[0.5,1.5]", run_dir=tmp_path)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "flexlab: invalid configuration: plant.lc = [0.5, 1.5] is invalid: every entry must be <= the link's "
        "length plant.l (the centre of mass lies on the link)"]


def test_options_tuned_for_the_arm_are_refused_on_the_paper_plant():
    with pytest.raises(ConfigError, match="tuned for plant 'twolink'"):
        resolve(paper_config("controller=eso_twolink"))
