/* flexlab's compiled integrators: the one entry-point signature, the return codes and the helpers
   every driver shares (defined in common.c).  flexlab/sim/native.py reads the return codes and the
   signature from this file: they are written here only.  Which drivers exist is not written here:
   each driver's .c declares its own entry point (FLEXLAB_EXPORT flexlab_driver flexlab_<name>;) and
   its Python class names that file and symbol (C_FILE, ENTRY: flexlab/sim/native.py).

   A library is one closed loop: the CasADi-generated functions of the loop (right-hand side, its
   Jacobian if the driver asks for it, the logged signals), one driver file and common.c, compiled
   with the loop's sizes and names as definitions (-DNATIVE_NX=... : NATIVE_NX, NATIVE_NSIG,
   NATIVE_SZ_ARG/RES/IW/W, NATIVE_RHS, NATIVE_SIGNALS [, NATIVE_JAC]; model_defines() in
   flexlab/sim/native.py). */
#ifndef FLEXLAB_NATIVE_H
#define FLEXLAB_NATIVE_H

#if !defined(NATIVE_NX) || !defined(NATIVE_NSIG) || !defined(NATIVE_RHS) || !defined(NATIVE_SIGNALS)
#error "compile with the loop's definitions: -DNATIVE_NX=... (see flexlab.sim.native.model_defines)"
#endif

#define NX NATIVE_NX

/* How a run ended. */
enum flexlab_status {
  FLEXLAB_OK = 0,         /* every grid point reached */
  FLEXLAB_DIVERGED = 1,   /* an output sample with a state non-finite or beyond its bound */
  FLEXLAB_MAX_STEPS = 2,  /* max_steps step attempts used up */
  FLEXLAB_UNDERFLOW = 3,  /* the step fell below the rounding of t */
  FLEXLAB_NONFINITE = 4,  /* the right-hand side stayed non-finite however small the step */
  FLEXLAB_STEP_FAILED = 5 /* a step the method could not complete */
};

/* The entry point flexlab_<name> of every driver.  Integrates x' = f(t, x, p) from x(grid[0]) = x0
   over the n_grid output times, each state i held within |x_i| <= bound[i] (NX bounds).  out: the
   states there (n_grid x NX, row-major; a run that diverges on a non-finite sample leaves it in the
   row after the rows kept); signals: NULL, or
   the logged signals there (NSIG x n_grid: one signal a row); n_out: rows kept; t_end: the time the
   run stopped; stats: accepted steps, failed step attempts, right-hand-side evaluations.  Returns an
   enum flexlab_status. */
typedef int flexlab_driver(const double *x0, const double *p, const double *grid, long long n_grid, double rtol,
                           double atol, const double *bound, long long max_steps, double *out, double *signals,
                           long long *n_out, double *t_end, long long *stats);

/* What a driver file marks its entry points with: FLEXLAB_EXPORT flexlab_driver flexlab_<name>; before
   defining it, so the compiler checks the definition against the signature above. */
#define FLEXLAB_EXPORT __attribute__((visibility("default")))

/* The CasADi-generated functions (model.c): arg = {&t, x, p}, res = {the one dense output}. */
int NATIVE_RHS(const double **arg, double **res, long long *iw, double *w, int mem);
int NATIVE_SIGNALS(const double **arg, double **res, long long *iw, double *w, int mem);
#ifdef NATIVE_JAC
int NATIVE_JAC(const double **arg, double **res, long long *iw, double *w, int mem);
#endif

/* One run: its parameters and outputs, CasADi's work arrays, the count of right-hand sides. */
typedef struct {
  const double *p, *grid;
  long long n_grid;
  const double *bound; /* NX bounds, one per state */
  double *out, *signals;
  long long *n_out;
  long long nfev;
  long long iw[NATIVE_SZ_IW + 1];
  double w[NATIVE_SZ_W + 1];
} flexlab_run;

/* Start a run from x0 at grid[0]: row 0 of out, *t_end.  Returns -1 if the run goes on, else how it
   ended there, its stats written: FLEXLAB_DIVERGED (x0 beyond its bounds) or FLEXLAB_OK (one grid point). */
int flexlab_start(flexlab_run *r, const double *x0, const double *p, const double *grid, long long n_grid,
                  const double *bound, double *out, double *signals, long long *n_out, double *t_end, long long *stats);
/* dx = f(t, x, p) */
void flexlab_rhs(flexlab_run *r, double t, const double *x, double *dx);
#ifdef NATIVE_JAC
/* J = df/dx at (t, x), NX x NX column-major */
void flexlab_jacobian(flexlab_run *r, double t, const double *x, double *J);
#endif
/* Row k of out (the state at grid[k]) has just been written.  Returns 1 if it is finite and every
   state within its bound: the row is kept (*n_out = k + 1) with its signals.  Otherwise 0: the run ends DIVERGED
   at grid[k], and the row is kept only if it is finite (it shows the excursion). */
int flexlab_keep_row(flexlab_run *r, long long k);
/* 1 if every entry is finite */
int flexlab_all_finite(const double *x);
/* stats = accepted steps, failed attempts, right-hand-side evaluations */
void flexlab_stats(const flexlab_run *r, long long *stats, long long accepted, long long failed);

#endif
