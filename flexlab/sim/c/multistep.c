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
     large share of a BDF run.  The same operations in the same order: the same numbers. */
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

/* The step controller's constants (CVODE's): biases of the order q - 1, q, q + 1 step estimates, the
   addend that keeps eta finite, and the least gain eta worth changing the step for. */
static const double BIAS1 = 6.0, BIAS2 = 6.0, BIAS3 = 10.0, ADDON = 1e-6, THRESH = 1.5;
#define GO_ON (-1) /* a phase's "the run goes on"; anything else is the enum flexlab_status that ends it */

/* One run of either method: the Nordsieck state, BDF's Newton matrix, the run's outputs, the work
   vectors and the step controller's memory. */
typedef struct {
  ms_state s;
  newton nw;
  flexlab_run r;
  double y[NX], fy[NX], acor[NX], tempv[NX]; /* corrector iterate, f(y), accumulated correction, scratch */
  double rtol, atol, hmax;
  double etamax;         /* the largest step ratio the next step may take (1 after a failure) */
  double dsm, acnrm;     /* the last converged step's error-test norm and correction norm */
  double keep_below[QMAX + 1]; /* keep_below[q]: BIAS2 dsm below it means eta >= THRESH at order q */
  long long nst, nfail, attempts, max_steps;
  int qmax, last_failure, last_nonfinite; /* last_nonfinite: the last failure was a non-finite corrector */
} ms_run;

/* The start: history zn[0] = x0, zn[1] = h0 f(t0, x0) at order 1, with LSODE's initial step
   h0 = 1 / sqrt(1 / (tol w0^2) + tol |f0|^2).  Returns GO_ON, or FLEXLAB_NONFINITE if f(t0, x0) is. */
static int start_history(ms_run *m, const double *x0, double t0, double T) {
  ms_state *s = &m->s;
  m->nw.jcur = 0; m->nw.nst_lu = m->nw.nst_j = 0; m->nw.gamma = 0; m->nw.crate = 1.0;
  s->tn = t0;
  memcpy(s->zn[0], x0, sizeof m->y);
  set_weights(s, x0, m->rtol, m->atol);
  flexlab_rhs(&m->r, s->tn, x0, m->fy);
  if (!flexlab_all_finite(m->fy)) return FLEXLAB_NONFINITE;
  {
    double w0 = fmax(fabs(s->tn), fabs(T)), f0 = wrms(m->fy, s->ewt);
    s->h = fmin(1.0 / sqrt(1.0 / (m->rtol * w0 * w0) + m->rtol * f0 * f0), m->hmax);
  }
  for (int i = 0; i < NX; ++i) s->zn[1][i] = s->h * m->fy[i];
  s->q = 1; s->qwait = 2;
  return GO_ON;
}

/* The order and step the last accepted step chose (q', h'), applied to the history. */
static void apply_order_and_step(ms_state *s, int qprime, double hprime) {
  if (qprime != s->q) { adjust_order(s, qprime - s->q); s->qwait = s->q + 1; }
  rescale(s, hprime / s->h);
}

/* Adams' corrector: functional iteration y = zn0 + (h f(y) - zn1) / l1 from the prediction.  Returns 1
   if it converged (m->acnrm set); 0 if not, *nonfinite saying whether f(y) was non-finite. */
static int functional_corrector(ms_run *m, double rl1, int *nonfinite) {
  ms_state *s = &m->s;
  double delp = 0, crate = 1.0;
  int it = 0, test;
  memcpy(m->y, s->zn[0], sizeof m->y);
  memset(m->acor, 0, sizeof m->acor);
  flexlab_rhs(&m->r, s->tn, m->y, m->fy);
  for (;;) {
    double del;
    for (int i = 0; i < NX; ++i) {
      m->tempv[i] = rl1 * (s->h * m->fy[i] - s->zn[1][i]);
      m->y[i] = s->zn[0][i] + m->tempv[i];
      m->acor[i] = m->tempv[i] - m->acor[i];
    }
    del = wrms(m->acor, s->ewt); /* non-finite exactly when f(y) had a non-finite entry */
    *nonfinite = !isfinite(del);
    if (*nonfinite) return 0;
    memcpy(m->acor, m->tempv, sizeof m->acor);
    test = corrector_test(del, &delp, &it, &crate, s->tq[4]);
    if (test > 0) { m->acnrm = it == 0 ? del : wrms(m->acor, s->ewt); return 1; }
    if (test) return 0;
    flexlab_rhs(&m->r, s->tn, m->y, m->fy);
  }
}

/* BDF's Newton setup: a fresh Jacobian at the prediction if asked, then M = I - gamma J factored.
   Returns 0 if M is singular or non-finite. */
static int newton_setup(ms_run *m, double gamma, int fresh_j) {
  newton *nw = &m->nw;
  if (fresh_j) { flexlab_jacobian(&m->r, m->s.tn, m->s.zn[0], nw->J); nw->jcur = 1; nw->nst_j = m->nst; }
  if (!factor(nw, gamma)) return 0;
  nw->nst_lu = m->nst;
  nw->crate = 1.0;
  return 1;
}

/* BDF's Newton iteration (I - gamma J) delta = -(acor - gamma f(y) + zn1 / l1) from the prediction, with
   the factored M of gamma_M (the correction scaled by 2 / (1 + gamrat), gamrat = gamma / gamma_M).
   Returns 1 if it converged (m->acnrm set); 0 if not, *nonfinite saying whether f(y) was non-finite. */
static int newton_iteration(ms_run *m, double rl1, double gamma, double gamrat, int *nonfinite) {
  ms_state *s = &m->s;
  double delp = 0;
  int it = 0, test;
  memcpy(m->y, s->zn[0], sizeof m->y);
  memset(m->acor, 0, sizeof m->acor);
  flexlab_rhs(&m->r, s->tn, m->y, m->fy);
  for (;;) {
    double del;
    for (int i = 0; i < NX; ++i) m->tempv[i] = -(rl1 * s->zn[1][i] + m->acor[i] - gamma * m->fy[i]);
    solve(&m->nw, m->tempv);
    if (gamrat != 1.0)
      for (int i = 0; i < NX; ++i) m->tempv[i] *= 2.0 / (1.0 + gamrat);
    del = wrms(m->tempv, s->ewt);
    *nonfinite = !isfinite(del);
    if (*nonfinite) return 0;
    for (int i = 0; i < NX; ++i) { m->acor[i] += m->tempv[i]; m->y[i] = s->zn[0][i] + m->acor[i]; }
    test = corrector_test(del, &delp, &it, &m->nw.crate, s->tq[4]);
    if (test > 0) { m->acnrm = it == 0 ? del : wrms(m->acor, s->ewt); return 1; }
    if (test) return 0;
    flexlab_rhs(&m->r, s->tn, m->y, m->fy);
  }
}

/* BDF's corrector: M refactored after a failure, on the first step, MSBP steps after the last factorisation
   or when gamma moved by more than DGMAX; J re-evaluated after a convergence failure, on the first step or
   MSBJ steps after the last; once more with a fresh Jacobian if an old one failed to converge. */
static int newton_corrector(ms_run *m, double rl1, double gamma, int *nonfinite) {
  newton *nw = &m->nw;
  double gamrat = nw->gamma > 0 ? gamma / nw->gamma : 1.0;
  int setup = m->last_failure != NO_FAILURE || m->nst == 0 || m->nst >= nw->nst_lu + MSBP ||
              fabs(gamrat - 1.0) > DGMAX;
  int fresh_j = m->last_failure == PREV_CONV_FAIL || m->nst == 0 || m->nst >= nw->nst_j + MSBJ;
  int converged = 0;
  for (;;) {
    if (setup) {
      if (!newton_setup(m, gamma, fresh_j)) break;
      gamrat = 1.0;
    }
    converged = newton_iteration(m, rl1, gamma, gamrat, nonfinite);
    if (converged || nw->jcur) break;
    setup = fresh_j = 1;
  }
  nw->jcur = 0;
  return converged;
}

/* A corrector that did not converge: the step undone and retried at a quarter of its size.  Returns
   GO_ON, or after MAX_CONV_FAILS the status that ends the run. */
static int convergence_failure(ms_run *m, double saved_t, int *ncf, int nonfinite) {
  m->nfail++;
  m->etamax = 1.0;
  m->last_failure = PREV_CONV_FAIL;
  m->s.tn = saved_t;
  restore(&m->s);
  if (++*ncf == MAX_CONV_FAILS) return nonfinite ? FLEXLAB_NONFINITE : FLEXLAB_STEP_FAILED;
  rescale(&m->s, 0.25);
  return GO_ON;
}

/* A step that failed the local error test: undone and retried smaller (by the error estimate, at most
   x 0.1..0.2), from the fourth failure on one order lower at a tenth of the step, at order 1 with the
   history restarted from f.  Returns GO_ON, or after MAX_ERR_FAILS FLEXLAB_STEP_FAILED. */
static int error_test_failure(ms_run *m, double saved_t, int *nef) {
  ms_state *s = &m->s;
  m->nfail++;
  m->etamax = 1.0;
  m->last_failure = PREV_ERR_FAIL;
  s->tn = saved_t;
  restore(s);
  if (++*nef == MAX_ERR_FAILS) return FLEXLAB_STEP_FAILED;
  if (*nef <= 3) {
    double eta = isfinite(m->dsm) ? 1.0 / (pow(BIAS2 * m->dsm, 1.0 / (s->q + 1)) + ADDON) : 0.1;
    eta = fmax(0.1, eta);
    if (*nef >= 2) eta = fmin(eta, 0.2);
    rescale(s, eta);
  } else if (s->q > 1) {
    adjust_order(s, -1);
    s->qwait = s->q + 1;
    rescale(s, 0.1);
  } else { /* order 1 already: restart the history from f at the current point */
    s->h *= 0.1;
    flexlab_rhs(&m->r, s->tn, s->zn[0], m->fy);
    for (int i = 0; i < NX; ++i) s->zn[1][i] = s->h * m->fy[i];
    s->qwait = 10;
  }
  return GO_ON;
}

/* One step: predict, correct, test the local error; retried until it passes.  Returns GO_ON once a step
   passed (m->acor its correction, m->dsm its error), else the status that ends the run (s->tn where the
   history stands). */
static int attempt_step(ms_run *m) {
  ms_state *s = &m->s;
  int nef = 0, ncf = 0, nonfinite = 0; /* nonfinite: of the last corrector of this step that ran */
  for (;;) {
    double saved_t = s->tn, rl1, gamma;
    int converged, status;
    if (m->attempts >= m->max_steps) return FLEXLAB_MAX_STEPS;
    if (0.1 * fabs(s->h) <= fabs(s->tn) * DBL_EPSILON) return m->last_nonfinite ? FLEXLAB_NONFINITE : FLEXLAB_UNDERFLOW;
    m->attempts++;
    s->tn += s->h;
    predict(s);
    set_coefficients(s);
    rl1 = 1.0 / s->l[1];
    gamma = s->h * rl1;
    converged = s->bdf ? newton_corrector(m, rl1, gamma, &nonfinite) : functional_corrector(m, rl1, &nonfinite);
    m->last_nonfinite = !converged && nonfinite;
    if (!converged) {
      status = convergence_failure(m, saved_t, &ncf, nonfinite);
      if (status != GO_ON) return status;
      continue;
    }
    m->dsm = m->acnrm * s->tq[2];
    if (isfinite(m->dsm) && m->dsm <= 1.0) return GO_ON;
    status = error_test_failure(m, saved_t, &nef);
    if (status != GO_ON) return status;
  }
}

/* The step is accepted: the step history tau, the Nordsieck array corrected by l acor, and (one step
   before an order decision) the correction kept for the order q + 1 estimate. */
static void accept_step(ms_run *m) {
  ms_state *s = &m->s;
  m->last_failure = NO_FAILURE;
  m->nst++;
  for (int i = s->q; i >= 2; --i) s->tau[i] = s->tau[i - 1];
  if (s->q == 1 && m->nst > 1) s->tau[2] = s->tau[1];
  s->tau[1] = s->h;
  for (int j = 0; j <= s->q; ++j)
    for (int i = 0; i < NX; ++i) s->zn[j][i] += s->l[j] * m->acor[i];
  s->qwait--;
  if (s->qwait == 1 && s->q != m->qmax) { memcpy(s->zn[QMAX], m->acor, sizeof m->acor); s->saved_tq5 = s->tq[5]; }
}

/* The output samples the step passed, from the Nordsieck polynomial of order q; *k the next sample.
   Returns 0 if a sample ended the run (non-finite or beyond the bound: flexlab_keep_row). */
static int write_samples(ms_run *m, const double *grid, long long n_grid, long long *k, double *out) {
  ms_state *s = &m->s;
  while (*k < n_grid && grid[*k] <= s->tn) {
    double *row = out + *k * NX, x = (grid[*k] - s->tn) / s->h;
    memcpy(row, s->zn[s->q], sizeof m->y);
    for (int j = s->q - 1; j >= 0; --j)
      for (int i = 0; i < NX; ++i) row[i] = row[i] * x + s->zn[j][i];
    if (!flexlab_keep_row(&m->r, *k)) return 0;
    ++*k;
  }
  return 1;
}

/* The next step's order and size (q', h'): after a failure the same ones; otherwise every q + 1 steps
   the best of the orders q - 1, q, q + 1 by their biased step ratios, at order q in between, the step
   changed only when it grows by THRESH or more, at most by etamax and up to hmax. */
static void select_order_and_step(ms_run *m, int *qprime, double *hprime) {
  ms_state *s = &m->s;
  *qprime = s->q; *hprime = s->h;
  if (m->etamax == 1.0) {
    if (s->qwait < 2) s->qwait = 2;
    return;
  }
  /* same order: eta >= THRESH exactly when BIAS2 dsm <= keep_below[q] (up to rounding); pow only then */
  double eta = (s->qwait == 0 || BIAS2 * m->dsm <= m->keep_below[s->q])
                   ? 1.0 / (pow(BIAS2 * m->dsm, 1.0 / (s->q + 1)) + ADDON) : 1.0;
  if (s->qwait == 0) {
    double etaqm1 = 0, etaqp1 = 0, etaq = eta;
    s->qwait = 2;
    if (s->q > 1) {
      double ddn = wrms(s->zn[s->q], s->ewt) * s->tq[1];
      etaqm1 = 1.0 / (pow(BIAS1 * ddn, 1.0 / s->q) + ADDON);
    }
    if (s->q != m->qmax && s->saved_tq5 != 0.0) {
      double cquot = (s->tq[5] / s->saved_tq5) * pow(s->h / s->tau[2], s->q + 1), dup;
      for (int i = 0; i < NX; ++i) m->tempv[i] = m->acor[i] - cquot * s->zn[QMAX][i];
      dup = wrms(m->tempv, s->ewt) * s->tq[3];
      etaqp1 = 1.0 / (pow(BIAS3 * dup, 1.0 / (s->q + 2)) + ADDON);
    }
    eta = fmax(etaqm1, fmax(etaq, etaqp1));
    if (eta >= THRESH) {
      if (eta == etaqm1 && eta != etaq) *qprime = s->q - 1;
      else if (eta == etaqp1 && eta != etaq) {
        *qprime = s->q + 1;
        if (s->bdf) memcpy(s->zn[QMAX], m->acor, sizeof m->acor); /* the correction the BDF order increase uses */
      }
    }
  }
  if (eta < THRESH) {
    *qprime = s->q;
  } else {
    eta = fmin(eta, m->etamax);
    eta /= fmax(1.0, fabs(s->h) * eta / m->hmax);
    *hprime = s->h * eta;
  }
}

/* One body for both methods: start, then step by step (the order and step the last step chose, one
   accepted step, its output samples, new weights, the next order and step).  Not inlined into the two
   entry points (one copy to compile instead of two). */
__attribute__((noinline))
static int multistep(int bdf, const double *x0, const double *p, const double *grid, long long n_grid,
                     double rtol, double atol, const double *bound, long long max_steps, double *out, double *signals,
                     long long *n_out, double *t_end, long long *stats) {
  ms_run m;
  long long k = 1;
  double hprime;
  int qprime, status;
  memset(&m.s, 0, sizeof m.s);
  const int ended = flexlab_start(&m.r, x0, p, grid, n_grid, bound, out, signals, n_out, t_end, stats);
  if (ended >= 0) return ended;
  m.rtol = rtol; m.atol = atol; m.hmax = grid[n_grid - 1] - grid[0]; m.max_steps = max_steps;
  m.qmax = bdf ? 5 : QMAX;
  m.etamax = 1e4; m.dsm = 0; m.acnrm = 0;
  m.nst = m.nfail = m.attempts = 0;
  m.last_failure = NO_FAILURE; m.last_nonfinite = 0;
  for (int q = 1; q <= QMAX; ++q) m.keep_below[q] = pow(1.0 / THRESH - ADDON, q + 1);
  m.s.bdf = bdf;
  status = start_history(&m, x0, grid[0], grid[n_grid - 1]);
  if (status != GO_ON) { flexlab_stats(&m.r, stats, 0, 0); return status; }
  hprime = m.s.h; qprime = 1;
  while (k < n_grid) {
    if (m.nst > 0 && (hprime != m.s.h || qprime != m.s.q)) apply_order_and_step(&m.s, qprime, hprime);
    status = attempt_step(&m);
    if (status != GO_ON) break;
    accept_step(&m);
    if (!write_samples(&m, grid, n_grid, &k, out)) {
      *t_end = grid[k];
      flexlab_stats(&m.r, stats, m.nst, m.nfail);
      return FLEXLAB_DIVERGED;
    }
    set_weights(&m.s, m.s.zn[0], rtol, atol);
    select_order_and_step(&m, &qprime, &hprime);
    m.etamax = 10.0;
  }
  if (status == GO_ON) status = FLEXLAB_OK;
  *t_end = m.s.tn;
  flexlab_stats(&m.r, stats, m.nst, m.nfail);
  return status;
}

/* The two entry points, one per method: stats = accepted steps, failed step attempts (error test +
   convergence), right-hand-side evaluations. */
FLEXLAB_EXPORT flexlab_driver flexlab_adams, flexlab_bdf;

int flexlab_adams(const double *x0, const double *p, const double *grid, long long n_grid, double rtol, double atol,
                  const double *bound, long long max_steps, double *out, double *signals, long long *n_out, double *t_end,
                  long long *stats) {
  return multistep(0, x0, p, grid, n_grid, rtol, atol, bound, max_steps, out, signals, n_out, t_end, stats);
}

int flexlab_bdf(const double *x0, const double *p, const double *grid, long long n_grid, double rtol, double atol,
                const double *bound, long long max_steps, double *out, double *signals, long long *n_out, double *t_end,
                long long *stats) {
  return multistep(1, x0, p, grid, n_grid, rtol, atol, bound, max_steps, out, signals, n_out, t_end, stats);
}
