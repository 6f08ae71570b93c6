"""A whole simulation as one call of a compiled C integrator.

The loop's right-hand side is generated as C by CasADi and compiled in the
same translation unit as a small integrator driver (``flexlab.sim.dopri5``,
``flexlab.sim.adams``), so a whole run — steps, rejections, the output grid —
happens in C with no Python per step.  The library is built and cached by
:func:`flexlab.sim.compile.shared_library` (hash of the source, the compiler,
its flags and CasADi's version) and loaded with ``ctypes``, which releases the
GIL during the call: a batch runs samples on several threads.

Every driver has the same C signature and the same stops.  Divergence is
judged as in :class:`flexlab.sim.integrate.Simulator`: the run stops at the
first output sample that is non-finite or beyond ``sim.divergence_bound``.
A right-hand side that stays non-finite however small the step (the loop left
its domain) ends the run ``diverged`` too, as a SUNDIALS stop on a non-finite
right-hand side does.  ``sim.max_num_steps`` bounds the attempted steps of the
whole run; exhausting it, a step below the rounding of t otherwise, or a step
the method cannot complete is ``failed``.  A driver needs a C compiler: with none (or ``sim.compile =
never``) building it raises :class:`flexlab.config.validate.ConfigError`;
there is no fallback.
"""

from __future__ import annotations

import ctypes
import subprocess
import time

import casadi as ca
import numpy as np

from flexlab.config.schema import SimConfig
from flexlab.config.validate import ConfigError
from flexlab.sim.compile import find_compiler, generate_source, shared_library
from flexlab.sim.result import Status, beyond_bound_message

# Return codes shared by every driver (the C enums repeat them).
OK, DIVERGED, MAX_STEPS, UNDERFLOW, NONFINITE, STEP_FAILED = 0, 1, 2, 3, 4, 5
RHS_NAME, JAC_NAME = "flexlab_native_rhs", "flexlab_native_jac"


def native_functions(loop, jacobian: bool) -> list[ca.Function]:
    """The functions a driver calls: f(t, x, p), and if asked its dense Jacobian df/dx (column-major)."""
    rhs = ca.densify(loop.rhs)
    functions = [ca.Function(RHS_NAME, [loop.t, loop.X, loop.p], [rhs])]
    if jacobian:
        functions.append(ca.Function(JAC_NAME, [loop.t, loop.X, loop.p], [ca.densify(ca.jacobian(rhs, loop.X))]))
    return functions


def driver_header(functions: list[ca.Function]) -> str:
    """``#define``s that specialise a driver to the functions: names, state size, work-array sizes (the max)."""
    sizes = {"NX": functions[0].nnz_in(1), "RHS": functions[0].name()}
    if len(functions) > 1:
        sizes["JAC"] = functions[1].name()
    for size in ("sz_arg", "sz_res", "sz_iw", "sz_w"):
        sizes[size.upper()] = max(getattr(f, size)() for f in functions)
    return "".join(f"#define NATIVE_{k} {v}\n" for k, v in sizes.items())


# The right-hand side call and the output checks every driver uses (after driver_header).
COMMON = r"""
#include <float.h>
#include <math.h>
#include <string.h>

#define NX NATIVE_NX
enum { OK = 0, DIVERGED = 1, MAX_STEPS = 2, UNDERFLOW = 3, NONFINITE = 4, STEP_FAILED = 5 };

typedef struct {
  const double *p;
  casadi_int iw[NATIVE_SZ_IW + 1];
  casadi_real w[NATIVE_SZ_W + 1];
  long long nfev;
} rhs_ctx;

static void rhs(rhs_ctx *c, double t, const double *x, double *dx) {
  const casadi_real *arg[NATIVE_SZ_ARG + 1] = {0};
  casadi_real *res[NATIVE_SZ_RES + 1] = {0};
  arg[0] = &t; arg[1] = x; arg[2] = c->p; res[0] = dx;
  NATIVE_RHS(arg, res, c->iw, c->w, 0);
  c->nfev++;
}

#ifdef NATIVE_JAC
/* df/dx at (t, x), NX x NX column-major. */
static void jacobian(rhs_ctx *c, double t, const double *x, double *J) {
  const casadi_real *arg[NATIVE_SZ_ARG + 1] = {0};
  casadi_real *res[NATIVE_SZ_RES + 1] = {0};
  arg[0] = &t; arg[1] = x; arg[2] = c->p; res[0] = J;
  NATIVE_JAC(arg, res, c->iw, c->w, 0);
}
#endif

/* 1 if every entry is finite and within the bound (NaN fails the comparison). */
static int within(const double *x, double bound) {
  int ok = 1;
  for (int i = 0; i < NX; ++i) ok &= fabs(x[i]) <= bound;
  return ok;
}

static int all_finite(const double *x) {
  for (int i = 0; i < NX; ++i)
    if (!isfinite(x[i])) return 0;
  return 1;
}
"""


class NativeIntegrator:
    """A compiled integrator of one closed loop on the output grid ``grid``.

    Subclasses give ``NAME`` (the ``sim.integrator`` value and the C entry
    point ``flexlab_<NAME>``), ``DRIVER`` (its C source, or override
    :meth:`driver_source` when it depends on the model) and ``STEP_FAILED``
    (what a step the method cannot complete means, for the message).
    """

    NAME = ""
    DRIVER = ""
    JACOBIAN = False  # does the driver call jacobian()?
    STEP_FAILED = "the step could not be completed"

    def __init__(self, loop, cfg: SimConfig, grid: np.ndarray):
        start = time.perf_counter()
        compiler = find_compiler()
        if cfg.compile == "never" or compiler is None:
            why = ("sim.compile = never" if cfg.compile == "never"
                   else "no C compiler was found (cc/gcc on PATH, or $CC)")
            raise ConfigError("sim.integrator", self.NAME, f"the {self.NAME} integrator runs only as compiled C, "
                              f"and {why}; use sim.integrator = cvodes (CasADi's evaluator works without a compiler)")
        self.cfg, self.grid = cfg, np.ascontiguousarray(grid, float)
        self.nx, self.n_p = loop.X.numel(), loop.p.numel()
        functions = native_functions(loop, self.JACOBIAN)
        source = (generate_source(functions, [False] * len(functions)) + driver_header(functions) + COMMON
                  + self.driver_source(functions))
        try:
            self.library, self.cache_hit = shared_library(source, compiler)
        except (OSError, subprocess.CalledProcessError) as err:
            detail = getattr(err, "stderr", "") or str(err)
            raise RuntimeError(f"flexlab: compiling the {self.NAME} integrator failed: {str(detail)[:2000]}") from err
        self._library_handle = ctypes.CDLL(str(self.library))
        call = getattr(self._library_handle, f"flexlab_{self.NAME}")
        vec = np.ctypeslib.ndpointer(np.float64, flags="C_CONTIGUOUS")
        call.restype = ctypes.c_int
        call.argtypes = [vec, vec, vec, ctypes.c_longlong, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                         ctypes.c_longlong, vec, ctypes.POINTER(ctypes.c_longlong),
                         ctypes.POINTER(ctypes.c_double), np.ctypeslib.ndpointer(np.int64)]
        self._call = call
        self.build_time_s = time.perf_counter() - start

    def driver_source(self, functions: list[ca.Function]) -> str:
        """The driver's C source for the loop's functions (by default the same for every loop)."""
        return self.DRIVER

    def integrate(self, p: np.ndarray, x0: np.ndarray, out: np.ndarray) -> tuple[int, int, float, np.ndarray]:
        """Fill ``out`` (n_grid x nx); return (code, rows written, stop time, [accepted, rejected, f evals]).

        Releases the GIL while it runs, so threads may call it concurrently (with distinct ``out``).
        """
        x0, p = np.ascontiguousarray(x0, float), np.ascontiguousarray(p, float)
        if x0.shape != (self.nx,) or p.shape != (self.n_p,) or out.shape != (len(self.grid), self.nx):
            raise ValueError(f"{self.NAME}: x0 must have shape ({self.nx},), p ({self.n_p},) and out "
                             f"({len(self.grid)}, {self.nx}); got {x0.shape}, {p.shape}, {out.shape}")
        n_out, t_end, stats = ctypes.c_longlong(0), ctypes.c_double(0.0), np.zeros(3, np.int64)
        code = self._call(x0, p, self.grid,
                          len(self.grid), self.cfg.rtol, self.cfg.atol, self.cfg.divergence_bound,
                          self.cfg.max_num_steps, out, ctypes.byref(n_out), ctypes.byref(t_end), stats)
        return code, n_out.value, t_end.value, stats

    def judge(self, out: np.ndarray, code: int, n_out: int,
              t_end: float) -> tuple[np.ndarray, Status, str, float | None]:
        """States reached, status, message, stop time — as :meth:`Simulator.judge` reports them."""
        states, name = out[:n_out], self.NAME
        if code == OK:
            return states, Status.OK, "", None
        if code == DIVERGED:
            return states, Status.DIVERGED, beyond_bound_message(self.cfg.divergence_bound, t_end), t_end
        if code == NONFINITE:
            return (states, Status.DIVERGED, f"closed-loop right-hand side became non-finite at t = {t_end:.6g} s "
                    f"({name}: so did every retry with a smaller step)", t_end)
        if code == MAX_STEPS:
            return (states, Status.FAILED, f"{name}: sim.max_num_steps = {self.cfg.max_num_steps} steps used up "
                    f"at t = {t_end:.6g} s (rtol {self.cfg.rtol:g})", t_end)
        if code == UNDERFLOW:
            return (states, Status.FAILED, f"{name}: step size underflow at t = {t_end:.6g} s "
                    "(the step fell below the rounding of t)", t_end)
        return states, Status.FAILED, f"{name}: {self.STEP_FAILED} at t = {t_end:.6g} s", t_end

    def run(self, p: np.ndarray, x0: np.ndarray) -> tuple[np.ndarray, Status, str, float | None]:
        """One run: states on the grid (cut where it stopped), status, message, stop time."""
        out = np.empty((len(self.grid), self.nx))
        code, n_out, t_end, _ = self.integrate(p, x0, out)
        return self.judge(out, code, n_out, t_end)
