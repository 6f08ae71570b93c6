/* Classical Runge-Kutta 4 with a fixed step: RK4_SUBSTEPS steps per output interval (a definition,
   -DRK4_SUBSTEPS=2: see flexlab/sim/rk4.py).  No error control: rtol and atol are not used; max_steps
   bounds the steps of the whole run (sim.max_num_steps per sim.chunk_s, flexlab.sim.native.step_budget). */
#include <string.h>

#include "native.h"

#ifndef RK4_SUBSTEPS
#error "compile with -DRK4_SUBSTEPS=<steps per output interval>"
#endif

FLEXLAB_EXPORT flexlab_driver flexlab_rk4;

int flexlab_rk4(const double *x0, const double *p, const double *grid, long long n_grid, double rtol, double atol,
                const double *bound, long long max_steps, double *out, double *signals, long long *n_out, double *t_end,
                long long *stats) {
  double x[NX], xs[NX], k1[NX], k2[NX], k3[NX], k4[NX];
  flexlab_run r;
  long long nstep = 0;
  (void)rtol;
  (void)atol;
  const int ended = flexlab_start(&r, x0, p, grid, n_grid, bound, out, signals, n_out, t_end, stats);
  if (ended >= 0) return ended;
  memcpy(x, x0, sizeof x);
  for (long long k = 1; k < n_grid; ++k) {
    const double t0 = grid[k - 1], h = (grid[k] - t0) / RK4_SUBSTEPS;
    for (int j = 0; j < RK4_SUBSTEPS; ++j) {
      const double t = t0 + j * h;
      if (nstep >= max_steps) {
        *t_end = t;
        flexlab_stats(&r, stats, nstep, 0);
        return FLEXLAB_MAX_STEPS;
      }
      flexlab_rhs(&r, t, x, k1);
      for (int i = 0; i < NX; ++i) xs[i] = x[i] + h / 2 * k1[i];
      flexlab_rhs(&r, t + h / 2, xs, k2);
      for (int i = 0; i < NX; ++i) xs[i] = x[i] + h / 2 * k2[i];
      flexlab_rhs(&r, t + h / 2, xs, k3);
      for (int i = 0; i < NX; ++i) xs[i] = x[i] + h * k3[i];
      flexlab_rhs(&r, t + h, xs, k4);
      for (int i = 0; i < NX; ++i) x[i] += h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
      nstep++;
    }
    memcpy(out + k * NX, x, sizeof x);
    *t_end = grid[k];
    if (!flexlab_keep_row(&r, k)) {
      flexlab_stats(&r, stats, nstep, 0);
      return FLEXLAB_DIVERGED;
    }
  }
  flexlab_stats(&r, stats, nstep, 0);
  return FLEXLAB_OK;
}
