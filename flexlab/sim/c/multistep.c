/* CVODE's Adams-Moulton and BDF methods (see flexlab/sim/multistep.py for what and why). */
#include <float.h>
#include <math.h>
#include <string.h>

#include "native.h"

/* BDF's split of the states by the Jacobian's sparsity, as compiler definitions (partition_defines() in
   flexlab/sim/multistep.py): the sizes NA, NC, NCA, NAC and the index tables as comma lists. */
#ifndef AC_START_LIST
#error "compile with the loop's partition: -DNA=... -DAC_START_LIST=... (see flexlab.sim.multistep.partition_defines)"
#endif
static const int A_IDX[] = {A_IDX_LIST}, C_IDX[] = {C_IDX_LIST};
static const int CA_ROW[] = {CA_ROW_LIST}, CA_APOS[] = {CA_APOS_LIST}; /* M_CA entry e: C row, A column */
static const int AC_APOS[] = {AC_APOS_LIST}, AC_COL[] = {AC_COL_LIST}; /* M_AC entry e: A row, C column */
static const int AC_START[] = {AC_START_LIST}; /* A's k-th state owns M_AC entries AC_START[k] .. AC_START[k+1] */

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

/* The four coupling loops run over tables fixed when the library is built: fully unrolled (the trip
   counts are constants), the table entries fold into the code as the indices of straight-line code. */
#define UNROLLED _Pragma("GCC unroll 4096")

/* The couplings M_CA = -gamma J_CA and M_AC = -gamma J_AC, entry by entry. */
static void load_couplings(double *mca, double *mac, const double *J, double gamma) {
  UNROLLED
  for (int e = 0; e < NCA; ++e) mca[e] = -gamma * J[C_IDX[CA_ROW[e]] + A_IDX[CA_APOS[e]] * NX];
  UNROLLED
  for (int e = 0; e < NAC; ++e) mac[e] = -gamma * J[A_IDX[AC_APOS[e]] + C_IDX[AC_COL[e]] * NX];
}

/* S -= M_CA D^-1 M_AC, over the nonzero couplings only. */
static void schur_update(double *S, const double *mca, const double *mac, const double *d) {
  UNROLLED
  for (int e = 0; e < NCA; ++e) {
    const int k = CA_APOS[e];
    const double f = mca[e] / d[k];
    UNROLLED
    for (int e2 = AC_START[k]; e2 < AC_START[k + 1]; ++e2) S[CA_ROW[e] + AC_COL[e2] * NC] -= f * mac[e2];
  }
}

/* bc -= M_CA ya */
static void couple_to_c(double *bc, const double *mca, const double *ya) {
  UNROLLED
  for (int e = 0; e < NCA; ++e) bc[CA_ROW[e]] -= mca[e] * ya[CA_APOS[e]];
}

/* xa -= M_AC bc */
static void couple_to_a(double *xa, const double *mac, const double *bc) {
  UNROLLED
  for (int e = 0; e < NAC; ++e) xa[AC_APOS[e]] -= mac[e] * bc[AC_COL[e]];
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
  /* The triangular solves unrolled (NC is a constant): bc stays in registers.  As loops, each pass
     reloaded what the pass before had just stored as a vector, a store-forwarding stall that was a
     fifth of a BDF run.  The same operations in the same order: the same numbers. */
  UNROLLED
  for (int k = 0; k < NC; ++k) {
    const double *col = S + k * NC;
    UNROLLED
    for (int i = k + 1; i < NC; ++i) bc[i] -= col[i] * bc[k];
  }
  UNROLLED
  for (int k = NC - 1; k >= 0; --k) {
    const double *col = S + k * NC;
    bc[k] /= col[k];
    UNROLLED
    for (int i = 0; i < k; ++i) bc[i] -= col[i] * bc[k];
  }
  for (int a = 0; a < NA; ++a) ya[a] = b[A_IDX[a]];
  couple_to_a(ya, n->mac, bc); /* x_A = D^-1 (b_A - M_AC x_C) */
  for (int a = 0; a < NA; ++a) b[A_IDX[a]] = ya[a] / n->d[a];
  for (int c = 0; c < NC; ++c) b[C_IDX[c]] = bc[c];
}

/* The Newton linear solve on its own, for verification: b <- (I - gamma J)^-1 b, J column-major.
   Returns 0 if the matrix is singular. */
FLEXLAB_EXPORT int flexlab_newton_solve(const double *J, double gamma, double *b);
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
                     double rtol, double atol, double bound, long long max_steps, double *out, double *signals,
                     long long *n_out, double *t_end, long long *stats) {
  static const double BIAS1 = 6.0, BIAS2 = 6.0, BIAS3 = 10.0, ADDON = 1e-6, THRESH = 1.5;
  const int qmax = bdf ? 5 : QMAX;
  ms_state s;
  newton nw;
  flexlab_run r;
  double y[NX], fy[NX], acor[NX], tempv[NX], T = grid[n_grid - 1], hmax = T - grid[0];
  double etamax = 1e4, hprime, dsm = 0, acnrm = 0, keep_below[QMAX + 1];
  long long k = 1, nst = 0, nfail = 0, attempts = 0;
  int qprime, status = FLEXLAB_OK, last_failure = NO_FAILURE, last_nonfinite = 0; /* last failure non-finite */
  for (int q = 1; q <= QMAX; ++q) keep_below[q] = pow(1.0 / THRESH - ADDON, q + 1);
  memset(&s, 0, sizeof s);
  const int ended = flexlab_start(&r, x0, p, grid, n_grid, bound, out, signals, n_out, t_end, stats);
  if (ended >= 0) return ended;
  nw.jcur = 0; nw.nst_lu = nw.nst_j = 0; nw.gamma = 0; nw.crate = 1.0;
  s.bdf = bdf;
  s.tn = grid[0];
  memcpy(s.zn[0], x0, sizeof y);
  set_weights(&s, x0, rtol, atol);
  flexlab_rhs(&r, s.tn, x0, fy);
  if (!flexlab_all_finite(fy)) { flexlab_stats(&r, stats, 0, 0); return FLEXLAB_NONFINITE; }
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
      if (attempts >= max_steps) { status = FLEXLAB_MAX_STEPS; goto done; }
      if (0.1 * fabs(s.h) <= fabs(s.tn) * DBL_EPSILON) { status = last_nonfinite ? FLEXLAB_NONFINITE : FLEXLAB_UNDERFLOW; goto done; }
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
        flexlab_rhs(&r, s.tn, y, fy);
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
          flexlab_rhs(&r, s.tn, y, fy);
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
            if (fresh_j) { flexlab_jacobian(&r, s.tn, s.zn[0], nw.J); nw.jcur = 1; nw.nst_j = nst; }
            if (!factor(&nw, gamma)) break;
            nw.nst_lu = nst;
            nw.crate = 1.0;
            gamrat = 1.0;
          }
          memcpy(y, s.zn[0], sizeof y);
          memset(acor, 0, sizeof acor);
          flexlab_rhs(&r, s.tn, y, fy);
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
            flexlab_rhs(&r, s.tn, y, fy);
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
        if (++ncf == MAX_CONV_FAILS) { status = nonfinite ? FLEXLAB_NONFINITE : FLEXLAB_STEP_FAILED; goto done; }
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
      if (++nef == MAX_ERR_FAILS) { status = FLEXLAB_STEP_FAILED; goto done; }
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
        flexlab_rhs(&r, s.tn, s.zn[0], fy);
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
      if (!flexlab_keep_row(&r, k)) {
        *t_end = grid[k];
        flexlab_stats(&r, stats, nst, nfail);
        return FLEXLAB_DIVERGED;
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
  flexlab_stats(&r, stats, nst, nfail);
  return status;
}

/* The two entry points, one per method: stats = accepted steps, failed step attempts (error test +
   convergence), right-hand-side evaluations. */
FLEXLAB_EXPORT flexlab_driver flexlab_adams, flexlab_bdf;

int flexlab_adams(const double *x0, const double *p, const double *grid, long long n_grid, double rtol, double atol,
                  double bound, long long max_steps, double *out, double *signals, long long *n_out, double *t_end,
                  long long *stats) {
  return multistep(0, x0, p, grid, n_grid, rtol, atol, bound, max_steps, out, signals, n_out, t_end, stats);
}

int flexlab_bdf(const double *x0, const double *p, const double *grid, long long n_grid, double rtol, double atol,
                double bound, long long max_steps, double *out, double *signals, long long *n_out, double *t_end,
                long long *stats) {
  return multistep(1, x0, p, grid, n_grid, rtol, atol, bound, max_steps, out, signals, n_out, t_end, stats);
}
