"""CVODE's two linear multistep methods, as one C call per simulation: Adams–Moulton and BDF (``c/multistep.c``).

Why: on the paper's loop an explicit Runge–Kutta method needs ~15,000
right-hand-side evaluations at rtol 1e-7; Adams ~5,000 (two per step, no
linear algebra); BDF ~1,650 plus ~160 Jacobians and 27 x 27 LU factorisations
(the 0.01-s DSC filter makes the loop mildly stiff).  SUNDIALS does the same
work but spends ~3 µs of its own per step; here a step is a few vector
operations around the generated right-hand side.  The algorithms are CVODE's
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
judged by :mod:`flexlab.sim.native`; BDF's split of the states (:func:`partition`) is the one
generated part, ``partition.h``.
"""

from __future__ import annotations

import ctypes
import re

import casadi as ca
import numpy as np

from flexlab.config.schema import SimConfig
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


def partition_source(jacobian: ca.Sparsity) -> str:
    """The partition as C: sizes, index arrays, and the sparse couplings as straight-line code.

    ``M_CA`` (entries of C rows in A columns) and ``M_AC`` (A rows, C columns) are numbered in a
    fixed order; the three operations that use them — the Schur update of S, ``b_C -= M_CA y_A``
    and ``b_A -= M_AC x_C`` — are unrolled, since the lists are known when the model is compiled.
    """
    A, C = partition(jacobian)
    dense = np.array(ca.DM(jacobian, 1)) != 0
    where = {c: k for k, c in enumerate(C)}
    ca_pairs = [(where[i], a, i) for a in A for i in C if dense[i, a]]  # (row in C, state a, state i)
    ac_pairs = [(a, where[j], j) for a in A for j in C if dense[a, j]]
    ca_index = {(i, a): e for e, (_, a, i) in enumerate(ca_pairs)}
    ac_index = {(a, j): e for e, (a, _, j) in enumerate(ac_pairs)}
    a_pos = {a: k for k, a in enumerate(A)}
    load = "".join(f"  mca[{e}] = -gamma * J[{i} + {a} * NX];\n" for e, (_, a, i) in enumerate(ca_pairs))
    load += "".join(f"  mac[{e}] = -gamma * J[{a} + {j} * NX];\n" for e, (a, _, j) in enumerate(ac_pairs))
    schur = "".join(
        f"  {{ const double f = mca[{ca_index[(i, a)]}] / d[{a_pos[a]}];"
        + "".join(f" S[{where[i]} + {where[j]} * NC] -= f * mac[{ac_index[(a, j)]}];" for j in C if dense[a, j])
        + " }\n" for a in A for i in C if dense[i, a])
    to_c = "".join(f"  bc[{r}] -= mca[{e}] * ya[{a_pos[a]}];\n" for e, (r, a, _) in enumerate(ca_pairs))
    to_a = "".join(f"  xa[{a_pos[a]}] -= mac[{e}] * bc[{c}];\n" for e, (a, c, _) in enumerate(ac_pairs))

    def array(name: str, values: list[int]) -> str:
        return f"static const int {name}[] = {{{', '.join(map(str, values or [0]))}}};\n"

    def function(signature: str, body: str) -> str:  # (void) p: no unused-parameter warning when a list is empty
        names = re.findall(r"(\w+)(?:,|\)$)", signature)
        return f"static void {signature} {{\n  {' '.join(f'(void){n};' for n in names)}\n{body}}}\n"

    return ("/* generated by flexlab.sim.multistep: BDF's split of this loop's states */\n"
            f"#define NA {len(A)}\n#define NC {len(C)}\n#define NCA {len(ca_pairs)}\n#define NAC {len(ac_pairs)}\n"
            + array("A_IDX", A) + array("C_IDX", C)
            + function("load_couplings(double *mca, double *mac, const double *J, double gamma)", load)
            + function("schur_update(double *S, const double *mca, const double *mac, const double *d)", schur)
            + function("couple_to_c(double *bc, const double *mca, const double *ya)", to_c)
            + function("couple_to_a(double *xa, const double *mac, const double *bc)", to_a))


class Multistep(NativeIntegrator):
    """The library with both entry points (the same sources, so one cached library for Adams and BDF of a loop)."""

    C_FILE = "multistep.c"
    JACOBIAN = True

    def generated(self, functions: list[ca.Function]) -> dict[str, str]:
        return {"partition.h": partition_source(functions[0].sparsity_jac(1, 0))}

    def build(self, loop, sim_cfg: SimConfig, grid: np.ndarray) -> MultistepSolver:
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


class Adams(Multistep):
    """Compiled Adams–Moulton (orders 1–12, functional iteration)."""

    NAME = "adams"
    STEP_FAILED = "the step failed its error test or its corrector iteration repeatedly"


class BDF(Multistep):
    """Compiled BDF (orders 1–5, Newton with the exact Jacobian)."""

    NAME = "bdf"
    STEP_FAILED = "the step failed its error test or its Newton iteration repeatedly"
