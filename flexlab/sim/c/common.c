/* The helpers every flexlab driver shares (declared in native.h). */
#include <math.h>
#include <string.h>

#include "native.h"

int flexlab_start(flexlab_run *r, const double *x0, const double *p, const double *grid, long long n_grid,
                  const double *bound, double *out, double *signals, long long *n_out, double *t_end, long long *stats) {
  memset(r, 0, sizeof *r);
  r->p = p;
  r->grid = grid;
  r->n_grid = n_grid;
  r->bound = bound;
  r->out = out;
  r->signals = signals;
  r->n_out = n_out;
  *n_out = 0;
  memcpy(out, x0, NX * sizeof *out);
  *t_end = grid[0];
  if (!flexlab_keep_row(r, 0)) {
    flexlab_stats(r, stats, 0, 0);
    return FLEXLAB_DIVERGED;
  }
  if (n_grid == 1) {
    flexlab_stats(r, stats, 0, 0);
    return FLEXLAB_OK;
  }
  return -1;
}

/* One CasADi-generated function at (t, x, p) into res. */
static void evaluate(flexlab_run *r, int (*f)(const double **, double **, long long *, double *, int), double t,
                     const double *x, double *res) {
  const double *arg[NATIVE_SZ_ARG + 1] = {0};
  double *out[NATIVE_SZ_RES + 1] = {0};
  arg[0] = &t;
  arg[1] = x;
  arg[2] = r->p;
  out[0] = res;
  f(arg, out, r->iw, r->w, 0);
}

void flexlab_rhs(flexlab_run *r, double t, const double *x, double *dx) {
  evaluate(r, NATIVE_RHS, t, x, dx);
  r->nfev++;
}

#ifdef NATIVE_JAC
void flexlab_jacobian(flexlab_run *r, double t, const double *x, double *J) { evaluate(r, NATIVE_JAC, t, x, J); }
#endif

int flexlab_all_finite(const double *x) {
  for (int i = 0; i < NX; ++i)
    if (!isfinite(x[i])) return 0;
  return 1;
}

int flexlab_keep_row(flexlab_run *r, long long k) {
  const double *row = r->out + k * NX;
  int within = 1, finite = flexlab_all_finite(row);
  for (int i = 0; i < NX; ++i) within &= fabs(row[i]) <= r->bound[i]; /* NaN fails the comparison */
  if (finite && r->signals) {
    double sig[NATIVE_NSIG + 1];
    evaluate(r, NATIVE_SIGNALS, r->grid[k], row, sig);
    for (int j = 0; j < NATIVE_NSIG; ++j) r->signals[j * r->n_grid + k] = sig[j];
  }
  *r->n_out = k + finite;
  return within;
}

void flexlab_stats(const flexlab_run *r, long long *stats, long long accepted, long long failed) {
  stats[0] = accepted;
  stats[1] = failed;
  stats[2] = r->nfev;
}
