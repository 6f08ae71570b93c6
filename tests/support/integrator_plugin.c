/* A throw-away integrator from outside flexlab (tests/support/integrator_plugin.py names this file): Heun's
   method with Euler's as its embedded error estimate, the local error held below rtol |x| + atol (RMS
   norm) by the usual step-size controller, every step cut so that it lands on each output time. */
#include <math.h>
#include <string.h>

#include "native.h"

FLEXLAB_EXPORT flexlab_driver flexlab_heun_euler;

int flexlab_heun_euler(const double *x0, const double *p, const double *grid, long long n_grid, double rtol,
                       double atol, const double *bound, long long max_steps, double *out, double *signals,
                       long long *n_out, double *t_end, long long *stats) {
  double x[NX], k1[NX], k2[NX], euler[NX], heun[NX];
  flexlab_run r;
  long long accepted = 0, failed = 0;
  const int ended = flexlab_start(&r, x0, p, grid, n_grid, bound, out, signals, n_out, t_end, stats);
  if (ended >= 0) return ended;
  memcpy(x, x0, sizeof x);
  double t = grid[0], h = (grid[1] - grid[0]) / 8;
  for (long long k = 1; k < n_grid; ++k) {
    while (t < grid[k]) {
      if (accepted + failed >= max_steps) {
        *t_end = t;
        flexlab_stats(&r, stats, accepted, failed);
        return FLEXLAB_MAX_STEPS;
      }
      const int last = t + h >= grid[k];
      const double step = last ? grid[k] - t : h;
      if (step <= 1e-14 * fmax(1.0, fabs(t))) {
        *t_end = t;
        flexlab_stats(&r, stats, accepted, failed);
        return FLEXLAB_UNDERFLOW;
      }
      flexlab_rhs(&r, t, x, k1);
      for (int i = 0; i < NX; ++i) euler[i] = x[i] + step * k1[i];
      flexlab_rhs(&r, t + step, euler, k2);
      double sum = 0;
      for (int i = 0; i < NX; ++i) {
        heun[i] = x[i] + step / 2 * (k1[i] + k2[i]);
        const double e = (heun[i] - euler[i]) / (atol + rtol * fmax(fabs(x[i]), fabs(heun[i])));
        sum += e * e;
      }
      const double err = sqrt(sum / NX);
      if (!isfinite(err)) {
        failed++;
        h = step / 10;
        continue;
      }
      const double factor = fmin(5.0, fmax(0.2, 0.9 / sqrt(fmax(err, 1e-12))));
      if (err <= 1) {
        memcpy(x, heun, sizeof x);
        t = last ? grid[k] : t + step;
        accepted++;
        h = last ? fmax(h, step * factor) : step * factor; /* a step cut short at grid[k] keeps its size */
      } else {
        failed++;
        h = step * factor;
      }
    }
    memcpy(out + k * NX, x, sizeof x);
    *t_end = grid[k];
    if (!flexlab_keep_row(&r, k)) {
      flexlab_stats(&r, stats, accepted, failed);
      return FLEXLAB_DIVERGED;
    }
  }
  flexlab_stats(&r, stats, accepted, failed);
  return FLEXLAB_OK;
}
