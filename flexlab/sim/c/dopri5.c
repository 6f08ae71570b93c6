/* Dormand-Prince 5(4) with error control, after Hairer's dopri5.f (see flexlab/sim/dopri5.py). */
#include <float.h>
#include <math.h>
#include <string.h>

#include "native.h"

/* Dormand-Prince 5(4) tableau, error coefficients and dense-output coefficients (Hairer's dopri5.f). */
static const double c2 = 0.2, c3 = 0.3, c4 = 0.8, c5 = 8.0 / 9.0;
static const double a21 = 0.2, a31 = 3.0 / 40.0, a32 = 9.0 / 40.0,
    a41 = 44.0 / 45.0, a42 = -56.0 / 15.0, a43 = 32.0 / 9.0,
    a51 = 19372.0 / 6561.0, a52 = -25360.0 / 2187.0, a53 = 64448.0 / 6561.0, a54 = -212.0 / 729.0,
    a61 = 9017.0 / 3168.0, a62 = -355.0 / 33.0, a63 = 46732.0 / 5247.0, a64 = 49.0 / 176.0,
    a65 = -5103.0 / 18656.0,
    a71 = 35.0 / 384.0, a73 = 500.0 / 1113.0, a74 = 125.0 / 192.0, a75 = -2187.0 / 6784.0, a76 = 11.0 / 84.0;
static const double e1 = 71.0 / 57600.0, e3 = -71.0 / 16695.0, e4 = 71.0 / 1920.0,
    e5 = -17253.0 / 339200.0, e6 = 22.0 / 525.0, e7 = -1.0 / 40.0;
static const double d1 = -12715105075.0 / 11282082432.0, d3 = 87487479700.0 / 32700410799.0,
    d4 = -10690763975.0 / 1880347072.0, d5 = 701980252875.0 / 199316789632.0,
    d6 = -1453857185.0 / 822651844.0, d7 = 69997945.0 / 29380423.0;

/* Hairer's initial step guess (order 5). */
static double initial_step(flexlab_run *r, double t, const double *y, const double *f0, double rtol, double atol,
                           double hmax) {
  double dnf = 0, dny = 0, y1[NX], f1[NX], der2 = 0, h, h1, der12;
  for (int i = 0; i < NX; ++i) {
    double sk = atol + rtol * fabs(y[i]);
    dnf += (f0[i] / sk) * (f0[i] / sk);
    dny += (y[i] / sk) * (y[i] / sk);
  }
  h = (dnf <= 1e-10 || dny <= 1e-10) ? 1e-6 : sqrt(dny / dnf) * 0.01;
  h = fmin(h, hmax);
  for (int i = 0; i < NX; ++i) y1[i] = y[i] + h * f0[i];
  flexlab_rhs(r, t + h, y1, f1);
  for (int i = 0; i < NX; ++i) {
    double sk = atol + rtol * fabs(y[i]), d = (f1[i] - f0[i]) / sk;
    der2 += d * d;
  }
  der2 = sqrt(der2) / h;
  der12 = fmax(fabs(der2), sqrt(dnf));
  h1 = der12 <= 1e-15 ? fmax(1e-6, fabs(h) * 1e-3) : pow(0.01 / der12, 0.2);
  h = fmin(fmin(100 * fabs(h), h1), hmax);
  return isfinite(h) && h > 0 ? h : 1e-6;
}

FLEXLAB_EXPORT flexlab_driver flexlab_dopri5;

/* The steps are not cut to hit the grid: samples come from the dense output, only the last step
   lands on T.  A step whose error estimate is non-finite is retried with a tenth of the step. */
int flexlab_dopri5(const double *x0, const double *p, const double *grid, long long n_grid, double rtol, double atol,
                   const double *bound, long long max_steps, double *out, double *signals, long long *n_out, double *t_end,
                   long long *stats) {
  const double beta = 0.04, expo1 = 0.2 - beta * 0.75, safe = 0.9, facc1 = 1.0 / 0.2, facc2 = 1.0 / 10.0;
  double y[NX], y1[NX], ys[NX], k1[NX], k2[NX], k3[NX], k4[NX], k5[NX], k6[NX], k7[NX];
  double r2[NX], r3[NX], r4[NX], r5[NX];
  flexlab_run r;
  double t = grid[0], T = grid[n_grid - 1], hmax = T - grid[0], h, facold = 1e-4;
  long long k = 1, naccept = 0, nreject = 0, nstep = 0;
  int reject = 0, nonfinite = 0, status = FLEXLAB_OK; /* nonfinite: the last rejection was a non-finite estimate */
  const int ended = flexlab_start(&r, x0, p, grid, n_grid, bound, out, signals, n_out, t_end, stats);
  if (ended >= 0) return ended;
  memcpy(y, x0, sizeof y);
  flexlab_rhs(&r, t, y, k1);
  h = initial_step(&r, t, y, k1, rtol, atol, hmax);
  for (;;) {
    int last = 0;
    double tn, err = 0;
    if (nstep >= max_steps) { status = FLEXLAB_MAX_STEPS; break; }
    if (0.1 * fabs(h) <= fabs(t) * DBL_EPSILON) { status = nonfinite ? FLEXLAB_NONFINITE : FLEXLAB_UNDERFLOW; break; }
    if (t + 1.01 * h >= T) { h = T - t; last = 1; }
    nstep++;
    for (int i = 0; i < NX; ++i) y1[i] = y[i] + h * a21 * k1[i];
    flexlab_rhs(&r, t + c2 * h, y1, k2);
    for (int i = 0; i < NX; ++i) y1[i] = y[i] + h * (a31 * k1[i] + a32 * k2[i]);
    flexlab_rhs(&r, t + c3 * h, y1, k3);
    for (int i = 0; i < NX; ++i) y1[i] = y[i] + h * (a41 * k1[i] + a42 * k2[i] + a43 * k3[i]);
    flexlab_rhs(&r, t + c4 * h, y1, k4);
    for (int i = 0; i < NX; ++i) y1[i] = y[i] + h * (a51 * k1[i] + a52 * k2[i] + a53 * k3[i] + a54 * k4[i]);
    flexlab_rhs(&r, t + c5 * h, y1, k5);
    for (int i = 0; i < NX; ++i)
      ys[i] = y[i] + h * (a61 * k1[i] + a62 * k2[i] + a63 * k3[i] + a64 * k4[i] + a65 * k5[i]);
    tn = last ? T : t + h;
    flexlab_rhs(&r, tn, ys, k6);
    for (int i = 0; i < NX; ++i)
      y1[i] = y[i] + h * (a71 * k1[i] + a73 * k3[i] + a74 * k4[i] + a75 * k5[i] + a76 * k6[i]);
    flexlab_rhs(&r, tn, y1, k7);
    for (int i = 0; i < NX; ++i) {
      double sk = atol + rtol * fmax(fabs(y[i]), fabs(y1[i]));
      double e = h * (e1 * k1[i] + e3 * k3[i] + e4 * k4[i] + e5 * k5[i] + e6 * k6[i] + e7 * k7[i]) / sk;
      err += e * e;
    }
    err = sqrt(err / NX);
    if (!isfinite(err)) { h *= 0.1; reject = nonfinite = 1; nreject++; continue; }
    {
      double fac11 = pow(err, expo1);
      double fac = fmax(facc2, fmin(facc1, fac11 / pow(facold, beta) / safe));
      double hnew = h / fac;
      if (err > 1.0) {
        h = h / fmin(facc1, fac11 / safe);
        reject = 1;
        nonfinite = 0;
        nreject++;
        continue;
      }
      facold = fmax(err, 1e-4);
      naccept++;
      nonfinite = 0;
      for (int i = 0; i < NX; ++i) {
        r2[i] = y1[i] - y[i];
        r3[i] = h * k1[i] - r2[i];
        r4[i] = r2[i] - h * k7[i] - r3[i];
        r5[i] = h * (d1 * k1[i] + d3 * k3[i] + d4 * k4[i] + d5 * k5[i] + d6 * k6[i] + d7 * k7[i]);
      }
      while (k < n_grid && (grid[k] <= tn || (last && k == n_grid - 1))) {
        double *row = out + k * NX;
        if (grid[k] == tn || k == n_grid - 1) {
          memcpy(row, y1, sizeof y1);
        } else {
          double th = (grid[k] - t) / h, th1 = 1.0 - th;
          for (int i = 0; i < NX; ++i) row[i] = y[i] + th * (r2[i] + th1 * (r3[i] + th * (r4[i] + th1 * r5[i])));
        }
        if (!flexlab_keep_row(&r, k)) {
          *t_end = grid[k];
          flexlab_stats(&r, stats, naccept, nreject);
          return FLEXLAB_DIVERGED;
        }
        k++;
      }
      memcpy(k1, k7, sizeof k7);
      memcpy(y, y1, sizeof y1);
      t = tn;
      if (k >= n_grid) break;
      hnew = fmin(fabs(hnew), hmax);
      if (reject) hnew = fmin(hnew, fabs(h));
      reject = 0;
      h = hnew;
    }
  }
  *t_end = t;
  flexlab_stats(&r, stats, naccept, nreject);
  return status;
}
