"""CVODE's Adams and BDF methods compiled around the loop: against CVODES itself, a referee, exact solutions.

The stops, batch and no-compiler behaviour every compiled integrator shares are in test_native.py.
"""

from __future__ import annotations

import types

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexlab.bench.numpy_loop import NumpyLoop
from flexlab.config import compose, to_typed
from flexlab.sim import build_closed_loop
from flexlab.sim.integrate import Simulator, output_grid
from flexlab.sim.multistep import BDF, Adams, partition

METHODS = {"adams": Adams, "bdf": BDF}
CVODES_OPTIONS = {"adams": {"linear_multistep_method": "adams", "nonlinear_solver_iteration": "functional"},
                  "bdf": {"linear_multistep_method": "bdf", "linear_solver": "lapacklu"}}


def setup(*overrides: str):
    cfg = to_typed(compose(["+experiment=paper", *overrides]))
    return cfg, build_closed_loop(cfg)


@pytest.fixture(scope="module")
def referee():
    """scipy's DOP853 at rtol 1e-12 on the independent NumPy right-hand side of the paper loop."""
    cfg = setup()[0]
    numpy_loop, grid = NumpyLoop(cfg), output_grid(cfg.sim)
    sol = solve_ivp(numpy_loop.rhs, (0, cfg.sim.T), numpy_loop.x0, method="DOP853", t_eval=grid,
                    rtol=1e-12, atol=1e-14)
    assert sol.success
    return sol.y.T


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(METHODS))
def test_paper_run_within_cvodes_accuracy_of_the_referee(name, referee):
    """At the paper's rtol 1e-9 CVODES (BDF) is 1.1e-7 off the referee; the compiled methods as close."""
    cfg, loop = setup(f"sim.integrator={name}")
    result = Simulator(loop, cfg.sim).run()
    assert result.status.value == "ok"
    assert np.max(np.abs(result.states - referee)) < 3e-7


@pytest.mark.parametrize("rtol", [1e-7, 1e-9])
@pytest.mark.parametrize("name", sorted(METHODS))
def test_same_work_as_cvodes_with_the_same_method(name, rtol):
    """The formulas are CVODE's: steps and f evaluations within 15 % of CVODES's on the paper loop."""
    cfg, loop = setup(f"sim.rtol={rtol}")
    grid = output_grid(cfg.sim)
    dae = {"t": loop.t, "x": loop.X, "p": loop.p, "ode": loop.rhs}
    cvodes = ca.integrator("cvodes", "cvodes", dae, 0.0, grid[1:],
                           {"reltol": rtol, "abstol": cfg.sim.atol, "max_num_steps": 10**6, **CVODES_OPTIONS[name]})
    cvodes(x0=loop.x0, p=loop.p0)
    theirs = cvodes.stats()
    out = np.empty((len(grid), loop.X.numel()))
    code, _, _, (steps, _, evaluations) = METHODS[name]().build(loop, cfg.sim, grid).integrate(loop.p0, loop.x0, out)
    assert code == 0
    assert abs(steps / theirs["nsteps"] - 1) < 0.15
    assert abs(evaluations / theirs["nfevals"] - 1) < 0.15


@pytest.mark.slow
def test_bdf_takes_large_steps_on_a_stiff_problem_adams_cannot():
    """x' = -k (x - cos t), k = 1e4: BDF follows the slow solution in large steps, Adams is held by stability."""
    cfg, _ = setup("sim.T=2", "metrics.final_window_s=1", "sim.rtol=1e-8", "sim.atol=1e-10")
    grid, k = output_grid(cfg.sim), 1e4
    t, X, p = ca.SX.sym("t"), ca.SX.sym("X", 1), ca.SX.sym("p", 1)
    system = types.SimpleNamespace(t=t, X=X, p=p, rhs=-p[0] * (X - ca.cos(t)), signals=ca.Function("s", [t, X, p], [X]))
    a, b = k**2 / (1 + k**2), k / (1 + k**2)
    exact = (2.0 - a) * np.exp(-k * grid) + a * np.cos(grid) + b * np.sin(grid)
    steps = {}
    for name, cls in METHODS.items():
        out = np.empty((len(grid), 1))
        solver = cls().build(system, cfg.sim, grid)
        code, n_out, _, (steps[name], _, _) = solver.integrate(np.array([k]), np.array([2.0]), out)
        assert code == 0 and n_out == len(grid)
        assert np.max(np.abs(out[:, 0] - exact)) < 1e-6
    assert steps["bdf"] < 500 < 5000 < steps["adams"]


@pytest.mark.parametrize("gamma", [1e-3, 2e-2, 0.5])
def test_newton_solve_equals_a_dense_solve(gamma):
    """BDF's partitioned factorisation solves (I - gamma J) x = b like numpy, for the loop's Jacobian."""
    cfg, loop = setup("sim.integrator=bdf")
    bdf = BDF().build(loop, cfg.sim, output_grid(cfg.sim))
    jacobian = ca.Function("J", [loop.t, loop.X, loop.p], [ca.densify(ca.jacobian(loop.rhs, loop.X))])
    rng = np.random.default_rng(3)
    for _ in range(3):
        x = loop.x0 + rng.normal(scale=0.5, size=loop.x0.shape)
        J = np.array(jacobian(rng.uniform(0, 20), x, loop.p0))
        b = rng.normal(size=loop.x0.shape)
        expected = np.linalg.solve(np.eye(len(b)) - gamma * J, b)
        np.testing.assert_allclose(bdf.newton_solve(J, gamma, b), expected, rtol=1e-10, atol=1e-12)


def test_partition_of_the_paper_loop_leaves_a_core_of_ten():
    loop = setup()[1]
    sparsity = ca.Function("f", [loop.t, loop.X, loop.p], [loop.rhs]).sparsity_jac(1, 0)
    A, C = partition(sparsity)
    J = np.array(ca.DM(sparsity, 1)) != 0
    assert not (J[np.ix_(A, A)] & ~np.eye(len(A), dtype=bool)).any()  # J_AA diagonal
    assert [loop.state_names[i] for i in C] == ["x1", "x3", "x4", "xhat1", "xhat2", "xhat3", "xhat4",
                                                "z2", "z3", "z4"]


@pytest.mark.parametrize("seed", range(5))
def test_partition_is_a_maximal_independent_set(seed):
    """Any pattern: no two A states coupled, every C state coupled to some A state (else it would be in A)."""
    rng = np.random.default_rng(seed)
    pattern = rng.random((15, 15)) < 0.2
    rows, cols = np.nonzero(pattern)
    sparsity = ca.Sparsity.triplet(15, 15, rows.tolist(), cols.tolist())
    A, C = partition(sparsity)
    coupled = pattern | pattern.T
    np.fill_diagonal(coupled, False)
    assert sorted(A + C) == list(range(15))
    assert not coupled[np.ix_(A, A)].any()
    assert all(coupled[c, A].any() for c in C)


CONFIGS = {  # every kind of run the reports make: divergence, NN targets, baselines, another plant, noise
    "all_tau_fast": ["+experiment=paper", "controller.tau3=0.01", "controller.tau4=0.01"],
    "residual_nn": ["+experiment=paper", "controller.nn_target=residual"],
    "backstepping_observer": ["+experiment=baselines", "controller=backstepping", "controller.feedback=observer"],
    "eso": ["+experiment=baselines", "controller=eso"],
    "quanser_nn_dsc": ["+experiment=baselines_quanser", "controller=nn_dsc_quanser"],
    "measurement_noise": ["+experiment=paper", "scenario=noise", "scenario.noise.std=0.001"],
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(CONFIGS))
def test_same_verdicts_as_cvodes_across_the_experiments(case):
    """Status, stop time and final-window tracking as CVODES gives them, for both methods."""
    from flexlab.metrics import compute_metrics

    results = {}
    for name in ("cvodes", *METHODS):
        cfg = to_typed(compose([*CONFIGS[case], f"sim.integrator={name}"]))
        loop = build_closed_loop(cfg)
        result = Simulator(loop, cfg.sim).run()
        results[name] = (result.status.value, result.t_stop, compute_metrics(result, cfg, loop.layout)["max_abs_s1_final"])
    status, t_stop, tracking = results["cvodes"]
    finite = tracking is not None and np.isfinite(tracking)
    for name in METHODS:
        assert results[name][:2] == (status, t_stop), name
        if finite:
            assert results[name][2] == pytest.approx(tracking, rel=1e-4, abs=1e-8), name
        else:  # a run that did not finish has no final-window metric, whichever integrator ran it
            assert results[name][2] is None or not np.isfinite(results[name][2]), name


OTHER_LOOPS = {"eso": ["+experiment=paper", "controller=eso"],
               "twolink_eso": ["+experiment=twolink", "controller=eso_twolink"]}


# The two-link loop takes seconds per method: the slow part.
@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if c.startswith("twolink") else c
                                  for c in sorted(OTHER_LOOPS)])
@pytest.mark.parametrize("name", sorted(METHODS))
def test_as_accurate_as_cvodes_with_the_same_method_beyond_the_paper_loop(name, case):
    """Every phase of the driver (prediction, corrector, error test, order and step selection) does what
    CVODE's does on loops of other shapes than the paper's (the ESO's 7 states, the two-link arm's 22):
    the states as close as CVODES's same method at the same tolerances to CVODES at rtol 1e-12 (within
    2x its error, relative to each state's range), with steps and f evaluations within 15 % of its."""
    cfg = to_typed(compose(OTHER_LOOPS[case]))
    loop, grid = build_closed_loop(cfg), output_grid(cfg.sim)
    dae = {"t": loop.t, "x": loop.X, "p": loop.p, "ode": loop.rhs}

    def cvodes(options):
        integrator = ca.integrator("cvodes", "cvodes", dae, 0.0, grid[1:], {"max_num_steps": 10**7, **options})
        states = np.vstack([loop.x0, np.array(integrator(x0=loop.x0, p=loop.p0)["xf"]).T])
        return states, integrator.stats()

    reference, _ = cvodes({"reltol": 1e-12, "abstol": 1e-14})
    theirs, stats = cvodes({"reltol": cfg.sim.rtol, "abstol": cfg.sim.atol, **CVODES_OPTIONS[name]})
    out = np.empty((len(grid), loop.X.numel()))
    code, n_out, _, (steps, _, evaluations) = METHODS[name]().build(loop, cfg.sim, grid).integrate(loop.p0, loop.x0, out)
    assert code == 0 and n_out == len(grid)
    scale = np.abs(reference).max(axis=0) + 1.0
    ours_error = np.max(np.abs(out - reference) / scale)
    cvodes_error = np.max(np.abs(theirs - reference) / scale)
    assert ours_error <= 2.0 * cvodes_error
    assert abs(steps / stats["nsteps"] - 1) < 0.15
    assert abs(evaluations / stats["nfevals"] - 1) < 0.15
