"""CVODE's two linear multistep methods, as one C call per simulation: Adams–Moulton and BDF (``c/multistep.c``).

Why: on the paper's loop an explicit Runge–Kutta method needs several times
the right-hand-side evaluations of Adams (two per step, no linear algebra)
and BDF (fewer still, plus Jacobians and LU factorisations: the 0.01-s DSC
filter makes the loop mildly stiff); ``reports/bench`` has the work per run.
SUNDIALS does the same work but adds its own cost per step; here a step is a
few vector operations around the generated right-hand side.  The algorithms are CVODE's
(Hindmarsh et al., "SUNDIALS", ACM TOMS 31 (2005); the variable-coefficient
Nordsieck formulation of Jackson & Sacks-Davis, ACM TOMS 6 (1980) and Byrne &
Hindmarsh, ACM TOMS 1 (1975)), reimplemented in C:

* Nordsieck history ``zn[j] = h^j y^(j) / j!``, predictor by the Pascal shift;
  orders 1–12 (Adams) or 1–5 (BDF);
* fixed-leading-coefficient form: the corrector coefficients ``l`` and the
  error constants ``tq`` are recomputed from the actual step history
  (``cvSetAdams`` / ``cvSetBDF``), so step changes are exact; order changes
  adjust the history (``cvAdjustAdams`` / ``cvIncreaseBDF`` / ``cvDecreaseBDF``);
* corrector: Adams by functional (fixed-point) iteration; BDF by Newton with
  ``M = I - gamma J``, J the exact Jacobian of the generated code, M refactored
  (dense LU, partial pivoting) when gamma changed by > 30 %, after 20 steps or
  after a failure, J re-evaluated after 51 steps or a convergence failure, and
  the old-M correction scaled by ``2 / (1 + gamma / gamma_M)``; at most 3
  iterations, CVODE's convergence test ``del min(1, rate) <= 0.1 / tq[2]``;
* local error test in the RMS norm with weights ``rtol |y| + atol``; order
  and step chosen every ``q + 1`` steps among q - 1, q, q + 1 (biases 6, 6,
  10, threshold 1.5, growth <= 10 after the first step); up to 7 error-test
  failures (step x 0.1..0.2, then one order lower) and 10 convergence failures
  (step x 0.25) per step;
* output on the grid from the Nordsieck polynomial (order q, no extra f).

A right-hand side that returns a non-finite value counts as a convergence
failure; if it is still non-finite after every retry, or the steps shrink
below the rounding of t that way, the run ends ``diverged`` (as a SUNDIALS
stop on a non-finite right-hand side does); a step below the rounding of t
otherwise is a ``failed`` underflow.  The first step is
LSODE's estimate from the tolerance and |f(t0, x0)|.  Compiled, loaded and
judged by :mod:`flexlab.sim.native`; BDF's split of the states (:func:`partition`) reaches the C
as index tables in compiler definitions (:func:`partition_defines`).
"""

from __future__ import annotations

import ctypes

import casadi as ca
import numpy as np

from flexlab.config.schema import SimConfig
from flexlab.registry import register_integrator
from flexlab.sim.native import NativeIntegrator, NativeSolver


def partition(jacobian: ca.Sparsity) -> tuple[list[int], list[int]]:
    """States (A, C) such that the block J_AA is diagonal, A as large as greedy finds it.

    A is an independent set of the graph of J's off-diagonal structural nonzeros (either
    direction), grown from the states with the fewest couplings.  The DSC loop's adaptive
    weights and bounds form such a set (each depends on a few core states and itself), which
    leaves a dense core of 10 states: the Newton solve costs a 10 x 10 LU instead of 27 x 27.
    """
    n = jacobian.size1()
    rows, cols = jacobian.get_triplet()
    neighbours = [set() for _ in range(n)]
    for i, j in zip(rows, cols):
        if i != j:
            neighbours[i].add(j)
            neighbours[j].add(i)
    chosen: set[int] = set()
    for i in sorted(range(n), key=lambda k: (len(neighbours[k]), k)):
        if not neighbours[i] & chosen:
            chosen.add(i)
    return sorted(chosen), [i for i in range(n) if i not in chosen]


def partition_defines(jacobian: ca.Sparsity) -> dict[str, str]:
    """The partition as compiler definitions for ``multistep.c``: sizes and index tables (comma lists).

    ``M_CA`` (entries of C rows in A columns) and ``M_AC`` (A rows, C columns) are numbered in a
    fixed order, A's states outer: entry e of M_CA is row ``CA_ROW[e]`` of C, column ``CA_APOS[e]``
    of A; entry e of M_AC is row ``AC_APOS[e]`` of A, column ``AC_COL[e]`` of C, and A's k-th state
    owns the M_AC entries ``AC_START[k]`` to ``AC_START[k + 1]``.  The C loops over them in that order.
    """
    A, C = partition(jacobian)
    dense = np.array(ca.DM(jacobian, 1)) != 0
    ca_entries = [(r, k) for k, a in enumerate(A) for r, i in enumerate(C) if dense[i, a]]  # (row in C, A index)
    ac_entries = [(k, c) for k, a in enumerate(A) for c, j in enumerate(C) if dense[a, j]]  # (A index, column in C)
    ac_start = [sum(1 for k2, _ in ac_entries if k2 < k) for k in range(len(A) + 1)]

    def listed(values) -> str:
        return ",".join(map(str, values)) or "0"  # one placeholder: no zero-length arrays

    return {"NA": str(len(A)), "NC": str(len(C)), "NCA": str(len(ca_entries)), "NAC": str(len(ac_entries)),
            "A_IDX_LIST": listed(A), "C_IDX_LIST": listed(C),
            "CA_ROW_LIST": listed(r for r, _ in ca_entries), "CA_APOS_LIST": listed(k for _, k in ca_entries),
            "AC_APOS_LIST": listed(k for k, _ in ac_entries), "AC_COL_LIST": listed(c for _, c in ac_entries),
            "AC_START_LIST": listed(ac_start)}


class Multistep(NativeIntegrator):
    """The library with both entry points (the same sources, so one cached library for Adams and BDF of a loop)."""

    C_FILE = "multistep.c"
    JACOBIAN = True

    def defines(self, functions: list[ca.Function]) -> dict[str, str]:
        """The state partition of the Jacobian (BDF's Newton solve works on the dense core only)."""
        return partition_defines(functions[0].sparsity_jac(1, 0))

    def build(self, loop, sim_cfg: SimConfig, grid: np.ndarray) -> MultistepSolver:
        """The library of both methods for ``loop``, with BDF's Newton solve exposed."""
        return MultistepSolver(self, loop, sim_cfg, grid)


class MultistepSolver(NativeSolver):
    """A multistep library, with BDF's linear solve exposed for verification."""

    def newton_solve(self, J: np.ndarray, gamma: float, b: np.ndarray) -> np.ndarray:
        """(I - gamma J)^-1 b by BDF's own factorisation and solve (to verify them); raises if singular."""
        J = np.asfortranarray(J, float)
        x = np.array(b, float)
        if J.shape != (self.nx, self.nx) or x.shape != (self.nx,):
            raise ValueError(f"J must be {self.nx} x {self.nx} and b of length {self.nx}")
        solve = self._handle.flexlab_newton_solve
        solve.restype = ctypes.c_int
        solve.argtypes = [np.ctypeslib.ndpointer(np.float64, flags="F_CONTIGUOUS"), ctypes.c_double,
                          np.ctypeslib.ndpointer(np.float64, flags="C_CONTIGUOUS")]
        if not solve(J, gamma, x):
            raise np.linalg.LinAlgError("I - gamma J is singular")
        return x


@register_integrator
class Adams(Multistep):
    """Compiled Adams–Moulton (orders 1–12, functional iteration)."""

    NAME = "adams"
    ENTRY = "flexlab_adams"
    STEP_FAILED = "the step failed its error test or its corrector iteration repeatedly"


@register_integrator
class BDF(Multistep):
    """Compiled BDF (orders 1–5, Newton with the exact Jacobian)."""

    NAME = "bdf"
    ENTRY = "flexlab_bdf"
    STEP_FAILED = "the step failed its error test or its Newton iteration repeatedly"
