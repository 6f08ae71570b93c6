"""A whole simulation as one call of a compiled C integrator (the drivers in ``flexlab/sim/c``).

The loop's right-hand side (with its Jacobian when the driver needs it) and its logged signals are
generated as C by CasADi and linked with a fixed C driver (the integrator's ``C_FILE``: ``dopri5.c``,
``multistep.c``, ``rk4.c`` ...) and ``common.c``; the few model-dependent numbers (state and signal counts, work-array sizes, the
function names) are compiler definitions (``-DNATIVE_NX=27`` ...: :func:`model_defines`), so no C is
written by Python.  A whole run — steps, rejections, the output grid and the
signals at every output sample — happens in C with no Python per step.  The library is built,
verified and cached by :mod:`flexlab.sim.cache` and loaded with ``ctypes``, which releases the GIL
during the call: a batch runs samples on several threads.

Every driver has the one C signature and the return codes of ``c/native.h``, which this module
reads from there.  Divergence is judged as everywhere (:mod:`flexlab.sim.divergence`): the driver gets
every state's bound and stops at the first output sample with a state non-finite or beyond it; the
solver names that state from the sample the driver left in ``out``.  A right-hand side that stays non-finite
however small the step (the loop left its domain) ends the run ``diverged`` too, as a SUNDIALS stop
on a non-finite right-hand side does.  ``sim.max_num_steps`` bounds the attempted steps per ``sim.chunk_s``
of the horizon, as it bounds one chunk of the SUNDIALS route (the whole run may take
``max_num_steps * ceil(T / chunk_s)``); exhausting it, a step below the rounding of t otherwise, or a step the method cannot complete
is ``failed``.  A driver needs a C compiler: with none (or ``sim.compile = never``), or a compiler
that fails, building it raises :class:`flexlab.registry.rules.ConfigError` (one line); there is no
fallback.  A compile cache that cannot be written or trusted is the environment's fault, not the
integrator's: its :class:`flexlab.sim.cache.CacheError` (one line naming the folder) is raised as it is.
"""

from __future__ import annotations

import ctypes
import math
import re
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import ClassVar, Iterator

import casadi as ca
import numpy as np

from flexlab.config.schema import SimConfig
from flexlab.registry.rules import ConfigError
from flexlab.sim.cache import BuildError, CacheError, Source, find_compiler, load, no_compiler_reason
from flexlab.sim.compile import MODEL_FILE, Compiled, generate_source
from flexlab.sim.divergence import Crossing, crossing, state_bounds
from flexlab.sim.integrator import Integrator, LoopSolver, Trajectory
from flexlab.sim.result import Status

C_DIR = Path(__file__).with_name("c")
RHS_NAME, SIGNALS_NAME, JAC_NAME = "flexlab_native_rhs", "flexlab_native_signals", "flexlab_native_jac"
_C_TYPES = {"double": ctypes.c_double, "long long": ctypes.c_longlong, "int": ctypes.c_int}


def read_header(text: str) -> tuple[dict[str, int], list[tuple[str, object]]]:
    """The return codes (``enum flexlab_status``, without the ``FLEXLAB_`` prefix) and the driver signature
    (``typedef ... flexlab_driver``) as (parameter name, ctypes type) pairs, pointers as ``c_void_p``."""
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    enum = re.search(r"enum\s+flexlab_status\s*\{(.*?)\}", text, re.S)
    typedef = re.search(r"typedef\s+int\s+flexlab_driver\s*\((.*?)\)\s*;", text, re.S)
    if enum is None or typedef is None:
        raise ValueError("native.h: enum flexlab_status or typedef flexlab_driver not found")
    codes = {name.removeprefix("FLEXLAB_"): int(value)
             for name, value in re.findall(r"(\w+)\s*=\s*(\d+)", enum.group(1))}
    params = []
    for decl in typedef.group(1).split(","):
        match = re.fullmatch(r"\s*(?:const\s+)?([a-z ]+?)\s*(\*?)\s*(\w+)\s*", decl)
        if match is None or (not match.group(2) and match.group(1) not in _C_TYPES):
            raise ValueError(f"native.h: cannot read the parameter {decl.strip()!r} of flexlab_driver")
        params.append((match.group(3), ctypes.c_void_p if match.group(2) else _C_TYPES[match.group(1)]))
    return codes, params


CODES, SIGNATURE = read_header((C_DIR / "native.h").read_text())


def model_functions(loop, jacobian: bool) -> list[ca.Function]:
    """The functions a driver calls: f(t, x, p), the logged signals, and if asked the dense df/dx (column-major)."""
    t, X, p = loop.t, loop.X, loop.p
    rhs = ca.densify(loop.rhs)
    functions = [ca.Function(RHS_NAME, [t, X, p], [rhs]),
                 ca.Function(SIGNALS_NAME, [t, X, p], [ca.densify(loop.signals(t, X, p))])]
    if jacobian:
        functions.append(ca.Function(JAC_NAME, [t, X, p], [ca.densify(ca.jacobian(rhs, X))]))
    return functions


def model_defines(functions: list[ca.Function]) -> dict[str, str]:
    """``NATIVE_*`` for native.h: the names, the state and signal counts, CasADi's work-array sizes (the max)."""
    rhs, signals = functions[:2]
    defines = {"NX": rhs.nnz_in(1), "NSIG": signals.nnz_out(0), "RHS": RHS_NAME, "SIGNALS": SIGNALS_NAME}
    if len(functions) > 2:
        defines["JAC"] = JAC_NAME
    for size in ("sz_arg", "sz_res", "sz_iw", "sz_w"):
        defines[size.upper()] = max(getattr(f, size)() for f in functions)
    return {f"NATIVE_{k}": str(v) for k, v in defines.items()}


def step_budget(cfg) -> int:
    """Step attempts a whole run may take: ``sim.max_num_steps`` per ``sim.chunk_s`` of the horizon."""
    return cfg.max_num_steps * max(1, math.ceil(cfg.T / cfg.chunk_s))


class NativeIntegrator(Integrator):
    """A compiled C driver: the file ``C_FILE`` defines the entry point ``ENTRY`` (of the signature of
    ``c/native.h``).

    ``C_FILE`` is a name in ``flexlab/sim/c`` or a path to a file anywhere (a user's driver beside its
    module); it includes ``native.h``, which the build puts beside it.  ``JACOBIAN``: does the driver call
    the Jacobian; ``STEP_FAILED``: what a step the method cannot complete means, for the message;
    :meth:`defines`: the driver's own compiler definitions.
    """

    NEEDS_COMPILER = True
    C_FILE: ClassVar[str | Path] = ""
    ENTRY: ClassVar[str] = ""
    JACOBIAN: ClassVar[bool] = False
    STEP_FAILED: ClassVar[str] = "the step could not be completed"

    @classmethod
    def c_source(cls) -> Path:
        """The driver's C file."""
        return C_DIR / cls.C_FILE

    def defines(self, functions: list[ca.Function]) -> dict[str, str]:
        """Compiler definitions the driver's C needs beyond :func:`model_defines` (none by default)."""
        return {}

    def sources(self, functions: list[ca.Function]) -> list[Source]:
        """Every file of the library: CasADi's C, then flexlab's fixed C built with this loop's definitions."""
        defines = tuple({**model_defines(functions), **self.defines(functions)}.items())
        driver = self.c_source()
        return [Source(MODEL_FILE, generate_source(functions, [False] * len(functions)), ours=False),
                *(Source(path.name, path.read_text(), defines=defines)
                  for path in (C_DIR / "native.h", C_DIR / "common.c", driver))]

    def build(self, loop, sim_cfg: SimConfig, grid: np.ndarray) -> NativeSolver:
        """The driver's library for ``loop`` (built and cached on first use) on the output ``grid``."""
        return NativeSolver(self, loop, sim_cfg, grid)


class NativeSolver(LoopSolver):
    """A compiled driver's library for one closed loop on the output grid ``grid``."""

    def __init__(self, integrator: NativeIntegrator, loop, cfg: SimConfig, grid: np.ndarray):
        start = time.perf_counter()
        name = integrator.NAME
        compiler = find_compiler()
        if cfg.compile == "never" or compiler is None:
            why = "sim.compile = never" if cfg.compile == "never" else no_compiler_reason()
            raise ConfigError("sim.integrator", name, f"the {name} integrator runs only as compiled C, "
                              f"and {why}; use sim.integrator = cvodes (CasADi's evaluator works without a compiler)")
        self.integrator, self.cfg, self.grid = integrator, cfg, np.ascontiguousarray(grid, float)
        self.bounds = state_bounds(loop, cfg)
        self._bound_values = np.ascontiguousarray(self.bounds.values, float)
        functions = model_functions(loop, integrator.JACOBIAN)
        self.nx, self.n_p, self.n_signals = loop.X.numel(), loop.p.numel(), functions[1].nnz_out(0)
        try:
            library, self.library, self.cache_hit = load(integrator.sources(functions), compiler,
                                                         lambda path: ctypes.CDLL(str(path)))
        except CacheError:
            raise
        except BuildError as err:
            raise ConfigError("sim.integrator", name, f"the {name} integrator runs only as compiled C, "
                              f"and building it failed: {err}") from None
        self._handle = library
        self._call = getattr(library, integrator.ENTRY)
        self._call.restype = ctypes.c_int
        self._call.argtypes = [kind for _, kind in SIGNATURE]
        self.build_time_s = time.perf_counter() - start
        self.compiled = Compiled([], "compiled", self.library, self.cache_hit, self.build_time_s)

    def integrate(self, p: np.ndarray, x0: np.ndarray, out: np.ndarray,
                  signals: np.ndarray | None = None) -> tuple[int, int, float, np.ndarray]:
        """Fill ``out`` (n_grid x nx) and, if given, ``signals`` (n_signals x n_grid); return (code, rows
        written, stop time, [accepted steps, failed attempts, f evaluations]).

        Releases the GIL while it runs, so threads may call it concurrently (with distinct outputs).
        """
        x0, p = np.ascontiguousarray(x0, float), np.ascontiguousarray(p, float)
        n_grid = len(self.grid)
        if x0.shape != (self.nx,) or p.shape != (self.n_p,) or not _writable(out, (n_grid, self.nx)):
            raise ValueError(f"{self.integrator.NAME}: x0 must have shape ({self.nx},), p ({self.n_p},) (the loop's "
                             f"runtime parameters) and out ({n_grid}, {self.nx}), C-contiguous float64; got "
                             f"{x0.shape}, {p.shape}, {out.shape}")
        if signals is not None and not _writable(signals, (self.n_signals, n_grid)):
            raise ValueError(f"{self.integrator.NAME}: signals must have shape ({self.n_signals}, {n_grid}), "
                             f"C-contiguous float64; got {signals.shape}")
        n_out, t_end, stats = np.zeros(1, np.int64), np.zeros(1), np.zeros(3, np.int64)
        cfg = self.cfg
        values = {"x0": x0.ctypes.data, "p": p.ctypes.data, "grid": self.grid.ctypes.data, "n_grid": n_grid,
                  "rtol": cfg.rtol, "atol": cfg.atol, "bound": self._bound_values.ctypes.data, "max_steps": step_budget(cfg),
                  "out": out.ctypes.data, "signals": None if signals is None else signals.ctypes.data,
                  "n_out": n_out.ctypes.data, "t_end": t_end.ctypes.data, "stats": stats.ctypes.data}
        code = self._call(*(values[name] for name, _ in SIGNATURE))
        return code, int(n_out[0]), float(t_end[0]), stats

    def judge(self, out: np.ndarray, code: int, n_out: int,
              t_end: float) -> tuple[np.ndarray, Status, str, float | None, Crossing | None]:
        """States reached, status, message, stop time and the crossing — as the SUNDIALS route reports them."""
        states, name, cfg = out[:n_out], self.integrator.NAME, self.cfg
        if code == CODES["OK"]:
            return states, Status.OK, "", None, None
        if code == CODES["DIVERGED"]:  # the sample that crossed: the last kept, or the non-finite one after them
            row = int(np.searchsorted(self.grid, t_end))
            crossed = crossing(out[row], t_end, self.bounds)
            return states, Status.DIVERGED, crossed.message(), t_end, crossed
        if code == CODES["NONFINITE"]:
            return (states, Status.DIVERGED, f"closed-loop right-hand side became non-finite at t = {t_end:.6g} s "
                    f"({name}: so did every retry with a smaller step)", t_end, None)
        if code == CODES["MAX_STEPS"]:
            return (states, Status.FAILED, f"{name}: {step_budget(cfg)} steps (sim.max_num_steps = {cfg.max_num_steps} per "
                    f"sim.chunk_s = {cfg.chunk_s:g} s) used up at t = {t_end:.6g} s (rtol {cfg.rtol:g})", t_end, None)
        if code == CODES["UNDERFLOW"]:
            return (states, Status.FAILED, f"{name}: step size underflow at t = {t_end:.6g} s "
                    "(the step fell below the rounding of t)", t_end, None)
        return states, Status.FAILED, f"{name}: {self.integrator.STEP_FAILED} at t = {t_end:.6g} s", t_end, None

    def run(self, p: np.ndarray, x0: np.ndarray) -> Trajectory:
        """One C call: the states and every logged signal on the grid, judged as the SUNDIALS route judges."""
        start = time.perf_counter()
        out, signals = self._buffers()
        return self._trajectory(out, signals, *self.integrate(p, x0, out, signals)[:3], start)

    def batch(self, P: np.ndarray, X0: np.ndarray, workers: int, block: int) -> Iterator[Trajectory]:
        """Up to ``block`` samples in flight on the threads while finished ones are yielded, in order."""

        def one(k: int, out: np.ndarray, signals: np.ndarray) -> tuple:
            start = time.perf_counter()
            code, n_out, t_end, _ = self.integrate(P[k], X0[k], out, signals)
            return out, signals, code, n_out, t_end, time.perf_counter() - start

        def finished(future) -> Trajectory:
            *run, wall = future.result()
            return self._trajectory(*run, time.perf_counter() - wall)

        with ThreadPoolExecutor(workers) as pool:
            pending: deque = deque()
            for k in range(len(P)):
                pending.append(pool.submit(one, k, *self._buffers()))
                if len(pending) == block:
                    yield finished(pending.popleft())
            while pending:
                yield finished(pending.popleft())

    def _buffers(self) -> tuple[np.ndarray, np.ndarray]:
        return np.empty((len(self.grid), self.nx)), np.empty((self.n_signals, len(self.grid)))

    def _trajectory(self, out: np.ndarray, signals: np.ndarray, code: int, n_out: int, t_end: float,
                    start: float) -> Trajectory:
        states, status, message, t_stop, crossed = self.judge(out, code, n_out, t_end)
        return Trajectory(states, status, message, t_stop, signals[:, :n_out], time.perf_counter() - start, crossed)


def _writable(array: np.ndarray, shape: tuple[int, int]) -> bool:
    return (isinstance(array, np.ndarray) and array.shape == shape and array.dtype == np.float64
            and array.flags.c_contiguous and array.flags.writeable)
