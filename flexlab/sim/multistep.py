"""CVODE's two linear multistep methods, as one C call per simulation: Adams–Moulton and BDF.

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
judged by :class:`flexlab.sim.native.NativeIntegrator`.
"""

from __future__ import annotations

import ctypes

import casadi as ca
import numpy as np

from flexlab.sim.native import NativeIntegrator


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

    return (f"#define NA {len(A)}\n#define NC {len(C)}\n#define NCA {len(ca_pairs)}\n#define NAC {len(ac_pairs)}\n"
            + array("A_IDX", A) + array("C_IDX", C)
            + "static void load_couplings(double *mca, double *mac, const double *J, double gamma) {\n" + load + "}\n"
            + "static void schur_update(double *S, const double *mca, const double *mac, const double *d) {\n"
            + schur + "}\n"
            + "static void couple_to_c(double *bc, const double *mca, const double *ya) {\n" + to_c + "}\n"
            + "static void couple_to_a(double *xa, const double *mac, const double *bc) {\n" + to_a + "}\n")


DRIVER = r"""
/* ---- flexlab multistep driver (flexlab/sim/multistep.py), after CVODE ---- */
#define QMAX 12
#define MAX_ERR_FAILS 7
#define MAX_CONV_FAILS 10
#define MAX_ITERS 3
#define MSBP 20    /* steps between refactorisations of M */
#define MSBJ 51    /* steps between Jacobians */
#define DGMAX 0.3  /* |gamma / gamma_M - 1| that forces a refactorisation */

typedef struct {
  double zn[QMAX + 1][NX]; /* Nordsieck array: zn[j] = h^j y^(j) / j! */
  double tau[QMAX + 2];    /* tau[1] = last step, tau[2] = the one before, ... */
  double l[QMAX + 1], tq[6];
  double ewt[NX];          /* 1 / (rtol |y| + atol) */
  double h, tn, saved_tq5;
  int q, qwait, bdf;
  /* what l and tq were last computed for: order, qwait == 1, h and tau[1..q] */
  int coef_q, coef_qwait1;
  double coef_h[QMAX + 2];
} ms_state;

/* BDF's Newton matrix M = I - gamma J, split by the model's sparsity (see partition() in multistep.py):
   the NA states in A_IDX have a diagonal block M_AA = D, so M is solved through the dense NC x NC Schur
   complement S = M_CC - M_CA D^-1 M_AC (LU with partial pivoting, column-major) and the sparse couplings. */
typedef struct {
  double J[NX * NX];             /* df/dx, column-major */
  double d[NA + 1];              /* D */
  double mca[NCA + 1], mac[NAC + 1]; /* M_CA, M_AC entries in the order of the CA / AC lists */
  double S[NC * NC + 1], gamma, crate; /* crate: the corrector's convergence rate, kept until the next setup */
  int piv[NC + 1], jcur; /* (+ 1: no zero-length arrays when every state is in A) */
  long long nst_lu, nst_j;
} newton;

static double wrms(const double *v, const double *ewt) {
  double s = 0;
  for (int i = 0; i < NX; ++i) { double e = v[i] * ewt[i]; s += e * e; }
  return sqrt(s / NX);
}

static void set_weights(ms_state *s, const double *y, double rtol, double atol) {
  for (int i = 0; i < NX; ++i) s->ewt[i] = 1.0 / (rtol * fabs(y[i]) + atol);
}

/* sum_{i=0}^{iend} (-1)^i a[i] / (i + k) */
static double alt_sum(int iend, const double *a, int k) {
  double sum = 0, sign = 1;
  for (int i = 0; i <= iend; ++i) { sum += sign * a[i] / (i + k); sign = -sign; }
  return sum;
}

/* Adams: l[0..q] and tq[1..5] for the current step history (cvSetAdams). */
static void set_adams(ms_state *s) {
  int q = s->q;
  double m[QMAX + 1], hsum = s->h, M0, M1, xi;
  if (q == 1) {
    s->l[0] = s->l[1] = s->tq[1] = s->tq[5] = 1.0;
    s->tq[2] = 0.5; s->tq[3] = 1.0 / 12.0; s->tq[4] = 0.1 / s->tq[2];
    return;
  }
  m[0] = 1.0;
  for (int i = 1; i <= q; ++i) m[i] = 0.0;
  for (int j = 1; j < q; ++j) { /* m: coefficients of prod_{i<=j} (1 + x / xi_i) */
    if (j == q - 1 && s->qwait == 1) s->tq[1] = q * alt_sum(q - 2, m, 2) / m[q - 2];
    double xi_inv = s->h / hsum;
    for (int i = j; i >= 1; --i) m[i] += m[i - 1] * xi_inv;
    hsum += s->tau[j];
  }
  M0 = alt_sum(q - 1, m, 1);
  M1 = alt_sum(q - 1, m, 2);
  s->l[0] = 1.0;
  for (int i = 1; i <= q; ++i) s->l[i] = (m[i - 1] / i) / M0;
  xi = hsum / s->h;
  s->tq[2] = M1 / M0 / xi;
  s->tq[5] = xi / s->l[q];
  if (s->qwait == 1) {
    for (int i = q; i >= 1; --i) m[i] += m[i - 1] / xi;
    s->tq[3] = alt_sum(q, m, 2) / M0 / (q + 1);
  }
  s->tq[4] = 0.1 / s->tq[2];
}

/* BDF: l[0..q] and tq[1..5] for the current step history (cvSetBDF, cvSetTqBDF). */
static void set_bdf(ms_state *s) {
  int q = s->q;
  double alpha0 = -1.0, alpha0_hat = -1.0, xi_inv = 1.0, xistar_inv = 1.0, hsum = s->h;
  double A1, A2, A3, A4, A5, A6, C, Cpinv, Cppinv;
  s->l[0] = s->l[1] = 1.0;
  for (int i = 2; i <= q; ++i) s->l[i] = 0.0;
  if (q > 1) {
    for (int j = 2; j < q; ++j) {
      hsum += s->tau[j - 1];
      xi_inv = s->h / hsum;
      alpha0 -= 1.0 / j;
      for (int i = j; i >= 1; --i) s->l[i] += s->l[i - 1] * xi_inv;
    }
    alpha0 -= 1.0 / q;
    xistar_inv = -s->l[1] - alpha0;
    hsum += s->tau[q - 1];
    xi_inv = s->h / hsum;
    alpha0_hat = -s->l[1] - xi_inv;
    for (int i = q; i >= 1; --i) s->l[i] += s->l[i - 1] * xistar_inv;
  }
  A1 = 1.0 - alpha0_hat + alpha0;
  A2 = 1.0 + q * A1;
  s->tq[2] = fabs(A1 / (alpha0 * A2));
  s->tq[5] = fabs(A2 * xistar_inv / (s->l[q] * xi_inv));
  if (s->qwait == 1) {
    if (q > 1) {
      C = xistar_inv / s->l[q];
      A3 = alpha0 + 1.0 / q;
      A4 = alpha0_hat + xi_inv;
      Cpinv = (1.0 - A4 + A3) / A3;
      s->tq[1] = fabs(C * Cpinv);
    } else {
      s->tq[1] = 1.0;
    }
    hsum += s->tau[q];
    xi_inv = s->h / hsum;
    A5 = alpha0 - 1.0 / (q + 1);
    A6 = alpha0_hat - xi_inv;
    Cppinv = (1.0 - A6 + A5) / A2;
    s->tq[3] = fabs(Cppinv / (xi_inv * (q + 2) * A5));
  }
  s->tq[4] = 0.1 / s->tq[2];
}

/* l and tq, kept when order, step and history are those of the last call (a run of equal steps). */
static void set_coefficients(ms_state *s) {
  int q = s->q, same = q == s->coef_q && (s->qwait == 1) == s->coef_qwait1 && s->h == s->coef_h[0];
  for (int j = 1; same && j <= q; ++j) same = s->tau[j] == s->coef_h[j];
  if (same) return;
  s->coef_q = q; s->coef_qwait1 = s->qwait == 1; s->coef_h[0] = s->h;
  for (int j = 1; j <= q; ++j) s->coef_h[j] = s->tau[j];
  if (s->bdf) set_bdf(s); else set_adams(s);
}

static void predict(ms_state *s) {
  for (int k = 1; k <= s->q; ++k)
    for (int j = s->q; j >= k; --j)
      for (int i = 0; i < NX; ++i) s->zn[j - 1][i] += s->zn[j][i];
}

static void restore(ms_state *s) {
  for (int k = 1; k <= s->q; ++k)
    for (int j = s->q; j >= k; --j)
      for (int i = 0; i < NX; ++i) s->zn[j - 1][i] -= s->zn[j][i];
}

static void rescale(ms_state *s, double eta) {
  double r = 1.0;
  for (int j = 1; j <= s->q; ++j) {
    r *= eta;
    for (int i = 0; i < NX; ++i) s->zn[j][i] *= r;
  }
  s->h *= eta;
}

/* Order q -> q + dq (dq = +1 or -1) with the history kept consistent. */
static void adjust_order(ms_state *s, int dq) {
  int q = s->q;
  double l[QMAX + 2] = {0}, hsum, xi;
  if (!s->bdf && dq == 1) { /* cvAdjustAdams */
    for (int i = 0; i < NX; ++i) s->zn[q + 1][i] = 0.0;
  } else if (!s->bdf) {
    l[1] = 1.0; hsum = 0;
    for (int j = 1; j <= q - 2; ++j) {
      hsum += s->tau[j]; xi = hsum / s->h;
      for (int i = j + 1; i >= 1; --i) l[i] = l[i] * xi + l[i - 1];
    }
    for (int j = 1; j <= q - 2; ++j) l[j + 1] = q * (l[j] / (j + 1));
    for (int j = 2; j < q; ++j)
      for (int i = 0; i < NX; ++i) s->zn[j][i] -= l[j] * s->zn[q][i];
  } else if (dq == 1) { /* cvIncreaseBDF: zn[QMAX] holds the correction of the step before */
    double alpha0 = -1.0, alpha1 = 1.0, prod = 1.0, xiold = 1.0, A1;
    l[2] = 1.0; hsum = s->h;
    for (int j = 1; j < q; ++j) {
      hsum += s->tau[j + 1]; xi = hsum / s->h;
      prod *= xi; alpha0 -= 1.0 / (j + 1); alpha1 += 1.0 / xi;
      for (int i = j + 2; i >= 2; --i) l[i] = l[i] * xiold + l[i - 1];
      xiold = xi;
    }
    A1 = (-alpha0 - alpha1) / prod;
    for (int i = 0; i < NX; ++i) s->zn[q + 1][i] = A1 * s->zn[QMAX][i];
    for (int j = 2; j <= q; ++j)
      for (int i = 0; i < NX; ++i) s->zn[j][i] += l[j] * s->zn[q + 1][i];
  } else { /* cvDecreaseBDF */
    l[2] = 1.0; hsum = 0;
    for (int j = 1; j <= q - 2; ++j) {
      hsum += s->tau[j]; xi = hsum / s->h;
      for (int i = j + 2; i >= 2; --i) l[i] = l[i] * xi + l[i - 1];
    }
    for (int j = 2; j < q; ++j)
      for (int i = 0; i < NX; ++i) s->zn[j][i] -= l[j] * s->zn[q][i];
  }
  s->q += dq;
}

/* Factor M = I - gamma J: D, the couplings, and the LU of S.  Returns 0 if M is singular or non-finite. */
static int factor(newton *n, double gamma) {
  double *S = n->S;
  for (int a = 0; a < NA; ++a) {
    int i = A_IDX[a];
    n->d[a] = 1.0 - gamma * n->J[i + i * NX];
    if (!(n->d[a] != 0.0) || !isfinite(n->d[a])) return 0;
  }
  for (int c2 = 0; c2 < NC; ++c2)
    for (int c1 = 0; c1 < NC; ++c1)
      S[c1 + c2 * NC] = (c1 == c2) - gamma * n->J[C_IDX[c1] + C_IDX[c2] * NX];
  load_couplings(n->mca, n->mac, n->J, gamma);
  schur_update(S, n->mca, n->mac, n->d);
  for (int k = 0; k < NC; ++k) { /* LU of S, LAPACK's dgetf2 order: contiguous column operations */
    double *col = S + k * NC, inv;
    int p = k;
    for (int i = k + 1; i < NC; ++i)
      if (fabs(col[i]) > fabs(col[p])) p = i;
    n->piv[k] = p;
    if (!(col[p] != 0.0) || !isfinite(col[p])) return 0;
    if (p != k)
      for (int j = 0; j < NC; ++j) { double t = S[j * NC + k]; S[j * NC + k] = S[j * NC + p]; S[j * NC + p] = t; }
    inv = 1.0 / col[k];
    for (int i = k + 1; i < NC; ++i) col[i] *= inv;
    for (int j = k + 1; j < NC; ++j) {
      double *cj = S + j * NC, u = cj[k];
      if (u == 0.0) continue;
      for (int i = k + 1; i < NC; ++i) cj[i] -= col[i] * u;
    }
  }
  n->gamma = gamma;
  return 1;
}

/* b <- M^{-1} b from the factors. */
static void solve(const newton *n, double *b) {
  const double *S = n->S;
  double ya[NA + 1], bc[NC + 1];
  for (int c = 0; c < NC; ++c) bc[c] = b[C_IDX[c]];
  for (int a = 0; a < NA; ++a) ya[a] = b[A_IDX[a]] / n->d[a];
  couple_to_c(bc, n->mca, ya); /* b_C - M_CA D^-1 b_A */
  for (int k = 0; k < NC; ++k) { /* S x_C = that */
    int p = n->piv[k];
    if (p != k) { double t = bc[k]; bc[k] = bc[p]; bc[p] = t; }
  }
  for (int k = 0; k < NC; ++k) {
    const double *col = S + k * NC;
    for (int i = k + 1; i < NC; ++i) bc[i] -= col[i] * bc[k];
  }
  for (int k = NC - 1; k >= 0; --k) {
    const double *col = S + k * NC;
    bc[k] /= col[k];
    for (int i = 0; i < k; ++i) bc[i] -= col[i] * bc[k];
  }
  for (int a = 0; a < NA; ++a) ya[a] = b[A_IDX[a]];
  couple_to_a(ya, n->mac, bc); /* x_A = D^-1 (b_A - M_AC x_C) */
  for (int a = 0; a < NA; ++a) b[A_IDX[a]] = ya[a] / n->d[a];
  for (int c = 0; c < NC; ++c) b[C_IDX[c]] = bc[c];
}

/* The Newton linear solve on its own, for verification: b <- (I - gamma J)^-1 b, J column-major.
   Returns 0 if the matrix is singular. */
int flexlab_newton_solve(const double *J, double gamma, double *b) {
  newton n;
  memcpy(n.J, J, sizeof n.J);
  if (!factor(&n, gamma)) return 0;
  solve(&n, b);
  return 1;
}

enum { NO_FAILURE, PREV_CONV_FAIL, PREV_ERR_FAIL };

/* CVODE's corrector test after iteration m (0-based) with correction norm del: 1 converged
   (del min(1, rate) <= tq[4]), -1 given up (MAX_ITERS, or diverging: del > 2 delp), 0 iterate again. */
static int corrector_test(double del, double *delp, int *m, double *crate, double tq4) {
  if (*m > 0) *crate = fmax(0.3 * *crate, del / *delp);
  if (del * fmin(1.0, *crate) / tq4 <= 1.0) return 1;
  if (++*m == MAX_ITERS || (*m >= 2 && del > 2.0 * *delp)) return -1;
  *delp = del;
  return 0;
}

/* One body for both methods; not inlined into the two entry points (halves the compile time). */
__attribute__((noinline))
static int multistep(int bdf, const double *x0, const double *p, const double *grid, long long n_grid,
                     double rtol, double atol, double bound, long long max_steps, double *out, long long *n_out,
                     double *t_end, long long *stats) {
  static const double BIAS1 = 6.0, BIAS2 = 6.0, BIAS3 = 10.0, ADDON = 1e-6, THRESH = 1.5;
  const int qmax = bdf ? 5 : QMAX;
  ms_state s;
  newton nw;
  rhs_ctx c;
  double y[NX], fy[NX], acor[NX], tempv[NX], T = grid[n_grid - 1], hmax = T - grid[0];
  double etamax = 1e4, hprime, dsm = 0, acnrm = 0, keep_below[QMAX + 1];
  long long k = 1, nst = 0, nfail = 0, attempts = 0;
  int qprime, status = OK, last_failure = NO_FAILURE, last_nonfinite = 0; /* last failure non-finite */
  for (int q = 1; q <= QMAX; ++q) keep_below[q] = pow(1.0 / THRESH - ADDON, q + 1);
  memset(&s, 0, sizeof s);
  memset(&c, 0, sizeof c);
  nw.jcur = 0; nw.nst_lu = nw.nst_j = 0; nw.gamma = 0; nw.crate = 1.0;
  s.bdf = bdf;
  c.p = p;
  s.tn = grid[0];
  *t_end = s.tn;
  memcpy(s.zn[0], x0, sizeof y);
  if (!within(x0, bound)) {
    if (all_finite(x0)) { memcpy(out, x0, sizeof y); *n_out = 1; } else *n_out = 0;
    return DIVERGED;
  }
  memcpy(out, x0, sizeof y);
  if (n_grid == 1) { *n_out = 1; return OK; }
  set_weights(&s, x0, rtol, atol);
  rhs(&c, s.tn, x0, fy);
  if (!all_finite(fy)) { *n_out = 1; stats[0] = 0; stats[1] = 0; stats[2] = c.nfev; return NONFINITE; }
  { /* LSODE's initial step: h0 = 1 / sqrt(1 / (tol w0^2) + tol |f0|^2) */
    double w0 = fmax(fabs(s.tn), fabs(T)), f0 = wrms(fy, s.ewt);
    s.h = fmin(1.0 / sqrt(1.0 / (rtol * w0 * w0) + rtol * f0 * f0), hmax);
  }
  for (int i = 0; i < NX; ++i) s.zn[1][i] = s.h * fy[i];
  s.q = 1; s.qwait = 2; hprime = s.h; qprime = 1;
  while (k < n_grid) {
    int nef = 0, ncf = 0, nonfinite = 0;
    if (nst > 0 && (hprime != s.h || qprime != s.q)) {
      if (qprime != s.q) { adjust_order(&s, qprime - s.q); s.qwait = s.q + 1; }
      rescale(&s, hprime / s.h);
    }
    for (;;) { /* attempt the step until it passes the error test */
      double saved_t = s.tn, rl1, gamma;
      int converged = 0;
      if (attempts >= max_steps) { status = MAX_STEPS; goto done; }
      if (0.1 * fabs(s.h) <= fabs(s.tn) * DBL_EPSILON) { status = last_nonfinite ? NONFINITE : UNDERFLOW; goto done; }
      attempts++;
      s.tn += s.h;
      predict(&s);
      set_coefficients(&s);
      rl1 = 1.0 / s.l[1];
      gamma = s.h * rl1;
      if (!bdf) { /* functional iteration: y = zn0 + (h f(y) - zn1) / l1 */
        double delp = 0, crate = 1.0;
        int m = 0, test;
        memcpy(y, s.zn[0], sizeof y);
        memset(acor, 0, sizeof acor);
        rhs(&c, s.tn, y, fy);
        for (;;) {
          double del;
          for (int i = 0; i < NX; ++i) {
            tempv[i] = rl1 * (s.h * fy[i] - s.zn[1][i]);
            y[i] = s.zn[0][i] + tempv[i];
            acor[i] = tempv[i] - acor[i];
          }
          del = wrms(acor, s.ewt); /* non-finite exactly when f(y) had a non-finite entry */
          nonfinite = !isfinite(del);
          if (nonfinite) break;
          memcpy(acor, tempv, sizeof acor);
          test = corrector_test(del, &delp, &m, &crate, s.tq[4]);
          if (test > 0) { acnrm = m == 0 ? del : wrms(acor, s.ewt); converged = 1; }
          if (test) break;
          rhs(&c, s.tn, y, fy);
        }
      } else { /* Newton: (I - gamma J) delta = -(acor - gamma f(y) + zn1 / l1) */
        double gamrat = nw.gamma > 0 ? gamma / nw.gamma : 1.0;
        int setup = last_failure != NO_FAILURE || nst == 0 || nst >= nw.nst_lu + MSBP ||
                    fabs(gamrat - 1.0) > DGMAX;
        int fresh_j = last_failure == PREV_CONV_FAIL || nst == 0 || nst >= nw.nst_j + MSBJ;
        for (;;) { /* once more with a fresh Jacobian if an old one failed to converge */
          double delp = 0;
          int m = 0, test;
          if (setup) {
            if (fresh_j) { jacobian(&c, s.tn, s.zn[0], nw.J); nw.jcur = 1; nw.nst_j = nst; }
            if (!factor(&nw, gamma)) break;
            nw.nst_lu = nst;
            nw.crate = 1.0;
            gamrat = 1.0;
          }
          memcpy(y, s.zn[0], sizeof y);
          memset(acor, 0, sizeof acor);
          rhs(&c, s.tn, y, fy);
          for (;;) {
            double del;
            for (int i = 0; i < NX; ++i) tempv[i] = -(rl1 * s.zn[1][i] + acor[i] - gamma * fy[i]);
            solve(&nw, tempv);
            if (gamrat != 1.0)
              for (int i = 0; i < NX; ++i) tempv[i] *= 2.0 / (1.0 + gamrat);
            del = wrms(tempv, s.ewt);
            nonfinite = !isfinite(del);
            if (nonfinite) break;
            for (int i = 0; i < NX; ++i) { acor[i] += tempv[i]; y[i] = s.zn[0][i] + acor[i]; }
            test = corrector_test(del, &delp, &m, &nw.crate, s.tq[4]);
            if (test > 0) { acnrm = m == 0 ? del : wrms(acor, s.ewt); converged = 1; }
            if (test) break;
            rhs(&c, s.tn, y, fy);
          }
          if (converged || nw.jcur) break;
          setup = fresh_j = 1;
        }
        nw.jcur = 0;
      }
      last_nonfinite = !converged && nonfinite;
      if (!converged) {
        nfail++;
        etamax = 1.0;
        last_failure = PREV_CONV_FAIL;
        s.tn = saved_t;
        restore(&s);
        if (++ncf == MAX_CONV_FAILS) { status = nonfinite ? NONFINITE : STEP_FAILED; goto done; }
        rescale(&s, 0.25);
        continue;
      }
      dsm = acnrm * s.tq[2];
      if (isfinite(dsm) && dsm <= 1.0) break;
      nfail++;
      etamax = 1.0;
      last_failure = PREV_ERR_FAIL;
      s.tn = saved_t;
      restore(&s);
      if (++nef == MAX_ERR_FAILS) { status = STEP_FAILED; goto done; }
      if (nef <= 3) {
        double eta = isfinite(dsm) ? 1.0 / (pow(BIAS2 * dsm, 1.0 / (s.q + 1)) + ADDON) : 0.1;
        eta = fmax(0.1, eta);
        if (nef >= 2) eta = fmin(eta, 0.2);
        rescale(&s, eta);
      } else if (s.q > 1) {
        adjust_order(&s, -1);
        s.qwait = s.q + 1;
        rescale(&s, 0.1);
      } else { /* order 1 already: restart the history from f at the current point */
        s.h *= 0.1;
        rhs(&c, s.tn, s.zn[0], fy);
        for (int i = 0; i < NX; ++i) s.zn[1][i] = s.h * fy[i];
        s.qwait = 10;
      }
    }
    /* the step is accepted: update the history */
    last_failure = NO_FAILURE;
    nst++;
    for (int i = s.q; i >= 2; --i) s.tau[i] = s.tau[i - 1];
    if (s.q == 1 && nst > 1) s.tau[2] = s.tau[1];
    s.tau[1] = s.h;
    for (int j = 0; j <= s.q; ++j)
      for (int i = 0; i < NX; ++i) s.zn[j][i] += s.l[j] * acor[i];
    s.qwait--;
    if (s.qwait == 1 && s.q != qmax) { memcpy(s.zn[QMAX], acor, sizeof acor); s.saved_tq5 = s.tq[5]; }
    /* output samples the step passed: the Nordsieck polynomial of order q */
    while (k < n_grid && grid[k] <= s.tn) {
      double *row = out + k * NX, x = (grid[k] - s.tn) / s.h;
      memcpy(row, s.zn[s.q], sizeof y);
      for (int j = s.q - 1; j >= 0; --j)
        for (int i = 0; i < NX; ++i) row[i] = row[i] * x + s.zn[j][i];
      if (!within(row, bound)) {
        *t_end = grid[k];
        *n_out = k + all_finite(row);
        stats[0] = nst; stats[1] = nfail; stats[2] = c.nfev;
        return DIVERGED;
      }
      k++;
    }
    set_weights(&s, s.zn[0], rtol, atol);
    /* the next step's order and size */
    qprime = s.q; hprime = s.h;
    if (etamax == 1.0) {
      if (s.qwait < 2) s.qwait = 2;
    } else {
      /* same order: eta >= THRESH exactly when BIAS2 dsm <= keep_below[q] (up to rounding); pow only then */
      double eta = (s.qwait == 0 || BIAS2 * dsm <= keep_below[s.q])
                       ? 1.0 / (pow(BIAS2 * dsm, 1.0 / (s.q + 1)) + ADDON) : 1.0;
      if (s.qwait == 0) {
        double etaqm1 = 0, etaqp1 = 0, etaq = eta;
        s.qwait = 2;
        if (s.q > 1) {
          double ddn = wrms(s.zn[s.q], s.ewt) * s.tq[1];
          etaqm1 = 1.0 / (pow(BIAS1 * ddn, 1.0 / s.q) + ADDON);
        }
        if (s.q != qmax && s.saved_tq5 != 0.0) {
          double cquot = (s.tq[5] / s.saved_tq5) * pow(s.h / s.tau[2], s.q + 1), dup;
          for (int i = 0; i < NX; ++i) tempv[i] = acor[i] - cquot * s.zn[QMAX][i];
          dup = wrms(tempv, s.ewt) * s.tq[3];
          etaqp1 = 1.0 / (pow(BIAS3 * dup, 1.0 / (s.q + 2)) + ADDON);
        }
        eta = fmax(etaqm1, fmax(etaq, etaqp1));
        if (eta >= THRESH) {
          if (eta == etaqm1 && eta != etaq) qprime = s.q - 1;
          else if (eta == etaqp1 && eta != etaq) {
            qprime = s.q + 1;
            if (bdf) memcpy(s.zn[QMAX], acor, sizeof acor); /* the correction the BDF order increase uses */
          }
        }
      }
      if (eta < THRESH) {
        qprime = s.q;
      } else {
        eta = fmin(eta, etamax);
        eta /= fmax(1.0, fabs(s.h) * eta / hmax);
        hprime = s.h * eta;
      }
    }
    etamax = 10.0;
  }
done:
  *t_end = s.tn;
  *n_out = k;
  stats[0] = nst; stats[1] = nfail; stats[2] = c.nfev;
  return status;
}

/* Same signature and stops as every flexlab driver (flexlab/sim/native.py).
   stats: accepted steps, failed step attempts (error test + convergence), right-hand-side evaluations. */
int flexlab_adams(const double *x0, const double *p, const double *grid, long long n_grid, double rtol,
                  double atol, double bound, long long max_steps, double *out, long long *n_out,
                  double *t_end, long long *stats) {
  return multistep(0, x0, p, grid, n_grid, rtol, atol, bound, max_steps, out, n_out, t_end, stats);
}

int flexlab_bdf(const double *x0, const double *p, const double *grid, long long n_grid, double rtol,
                double atol, double bound, long long max_steps, double *out, long long *n_out,
                double *t_end, long long *stats) {
  return multistep(1, x0, p, grid, n_grid, rtol, atol, bound, max_steps, out, n_out, t_end, stats);
}
"""


class Multistep(NativeIntegrator):
    """The library with both entry points (built once for Adams and BDF of one loop)."""

    JACOBIAN = True

    def driver_source(self, functions: list[ca.Function]) -> str:
        return partition_source(functions[0].sparsity_jac(1, 0)) + DRIVER

    def newton_solve(self, J: np.ndarray, gamma: float, b: np.ndarray) -> np.ndarray:
        """(I - gamma J)^-1 b by BDF's own factorisation and solve (to verify them); raises if singular."""
        J = np.asfortranarray(J, float)
        x = np.array(b, float)
        if J.shape != (self.nx, self.nx) or x.shape != (self.nx,):
            raise ValueError(f"J must be {self.nx} x {self.nx} and b of length {self.nx}")
        solve = self._library_handle.flexlab_newton_solve
        solve.restype = ctypes.c_int
        solve.argtypes = [np.ctypeslib.ndpointer(np.float64, flags="F_CONTIGUOUS"), ctypes.c_double,
                          np.ctypeslib.ndpointer(np.float64, flags="C_CONTIGUOUS")]
        if not solve(J, gamma, x):
            raise np.linalg.LinAlgError("I - gamma J is singular")
        return x


class Adams(Multistep):
    """Compiled Adams–Moulton (orders 1–12, functional iteration) of one closed loop on ``grid``."""

    NAME = "adams"
    STEP_FAILED = "the step failed its error test or its corrector iteration repeatedly"


class BDF(Multistep):
    """Compiled BDF (orders 1–5, Newton with the exact Jacobian) of one closed loop on ``grid``."""

    NAME = "bdf"
    STEP_FAILED = "the step failed its error test or its Newton iteration repeatedly"
