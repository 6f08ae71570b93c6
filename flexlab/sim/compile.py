"""Compile CasADi functions to a shared library with the system C compiler, or fall back to CasADi's evaluator.

CasADi generates C for the functions (plus the Jacobians an implicit integrator asks for), the
verified on-disk cache of :mod:`flexlab.sim.cache` builds (or finds) one shared library, and
``casadi.external`` loads it back as ``Function`` objects with the same names, inputs and outputs.

With no compiler (or ``mode = "never"``), or when the compiler or the cache's disk fails, the functions
are returned as they are and CasADi's own evaluator runs them: slower, same numbers (the flags avoid
``-ffast-math`` and fused multiply-add contraction for that reason), with a one-line log of why.  A
cache folder another user could write is no such fault: :class:`flexlab.sim.cache.UntrustedCache` is
raised, as for the compiled integrators, so that it gets fixed rather than worked around.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import casadi as ca

from flexlab.sim.cache import BuildError, Source, UntrustedCache, find_compiler, load, no_compiler_reason

MODES = ("auto", "never")
MODEL_FILE = "flexlab_model.c"

__all__ = ["MODES", "Compiled", "compile_functions", "find_compiler", "generate_source"]
log = logging.getLogger(__name__)


@dataclass
class Compiled:
    """The functions to call, and how they came to be."""

    functions: list[ca.Function]
    backend: str  # "compiled" | "casadi"
    library: Path | None = None
    cache_hit: bool = False
    compile_time_s: float = 0.0  # code generation + compiler (0 on a cache hit, except codegen)
    reason: str = ""  # why the fallback was taken
    timings: dict[str, float] = field(default_factory=dict)


def blockwise_jacobian(fn: ca.Function) -> ca.Function:
    """``fn.jacobian()`` (every output by every input, CasADi's ``jac_<name>`` signature) built one
    block at a time with ``casadi.jacobian``.

    Why: CasADi's own whole-function Jacobian picks forward or reverse mode by its overall
    shape, so with many parameter inputs its state block is rounded differently from the
    state Jacobian the evaluator gives the integrator; block by block, the compiled and the
    evaluated integration stay bit-for-bit the same.
    """
    full = fn.jacobian()
    inputs = [ca.SX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
    outputs = fn.call(inputs)
    nominal = [ca.SX.sym(full.name_in(fn.n_in() + i), fn.sparsity_out(i)) for i in range(fn.n_out())]
    blocks = [ca.jacobian(out, arg) for out in outputs for arg in inputs]
    return ca.Function(full.name(), inputs + nominal, blocks, full.name_in(), full.name_out())


def generate_source(functions: Sequence[ca.Function], with_jacobian: Sequence[bool]) -> str:
    """C source of the functions, each followed by its Jacobian when asked (``jac_<name>``).

    The C types are fixed (``double``, ``long long``) so that flexlab's own C can call them.
    """
    gen = ca.CodeGenerator(MODEL_FILE, {"with_header": False, "casadi_real": "double", "casadi_int": "long long int"})
    for fn, jac in zip(functions, with_jacobian):
        gen.add(fn)
        if jac:
            gen.add(blockwise_jacobian(fn))
    return gen.dump()


def compile_functions(functions: Sequence[ca.Function], with_jacobian: Sequence[bool] | None = None,
                      mode: str = "auto") -> Compiled:
    """Compiled versions of ``functions`` (same names and signatures), or the originals as fallback."""
    if mode not in MODES:
        raise ValueError(f"sim.compile = {mode!r} is invalid: must be one of {list(MODES)}")
    functions = list(functions)
    with_jacobian = list(with_jacobian) if with_jacobian is not None else [False] * len(functions)
    if mode == "never":
        return Compiled(functions, "casadi", reason="sim.compile = never")
    compiler = find_compiler()
    if compiler is None:
        reason = no_compiler_reason()
        log.warning("flexlab: %s; using CasADi's evaluator (slower, the same numbers)", reason)
        return Compiled(functions, "casadi", reason=reason)
    start = time.perf_counter()
    source = Source(MODEL_FILE, generate_source(functions, with_jacobian), ours=False)
    codegen_s = time.perf_counter() - start
    try:
        loaded, library, hit = load([source], compiler,
                                    lambda path: [ca.external(fn.name(), str(path)) for fn in functions])
    except UntrustedCache:
        raise
    except BuildError as err:
        log.warning("flexlab: compiling the model failed, using CasADi's evaluator: %s", err)
        return Compiled(functions, "casadi", reason=str(err))
    total = time.perf_counter() - start
    return Compiled(loaded, "compiled", library, hit, total,
                    timings={"codegen_s": codegen_s, "compile_and_load_s": total - codegen_s})
