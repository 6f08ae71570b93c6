"""Compile CasADi functions to a shared library with the system C compiler, cached on disk.

CasADi generates C for the functions (plus the Jacobians an implicit
integrator asks for), the system compiler builds one shared library, and
``casadi.external`` loads it back as ``Function`` objects with the same names,
inputs and outputs.  The library is named by a hash of everything that decides
its contents (the generated source, the compiler, its flags, the CasADi
version), so a second run with the same model loads it without compiling.

With no compiler (or ``mode = "never"``) the functions are returned as they
are and CasADi's own evaluator runs them: slower, same numbers.  The flags
avoid ``-ffast-math`` and fused multiply-add contraction for that reason.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import casadi as ca

MODES = ("auto", "never")
FLAGS = ("-O3", "-fPIC", "-shared", "-ffp-contract=off")
CACHE_ENV = "FLEXLAB_CACHE_DIR"


def cache_dir() -> Path:
    """Where compiled libraries live: ``$FLEXLAB_CACHE_DIR``, else ``~/.cache/flexlab/casadi``."""
    root = os.environ.get(CACHE_ENV)
    return Path(root) if root else Path.home() / ".cache" / "flexlab" / "casadi"


def find_compiler() -> str | None:
    """The C compiler to use: ``$CC`` if set (empty or missing means none), else cc or gcc on PATH."""
    if "CC" in os.environ:
        cc = os.environ["CC"].strip()
        return shutil.which(cc) if cc else None
    return shutil.which("cc") or shutil.which("gcc")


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
    """C source of the functions, each followed by its Jacobian when asked (``jac_<name>``)."""
    gen = ca.CodeGenerator("flexlab_model.c", {"with_header": False})
    for fn, jac in zip(functions, with_jacobian):
        gen.add(fn)
        if jac:
            gen.add(blockwise_jacobian(fn))
    return gen.dump()


def library_key(source: str, compiler: str) -> str:
    """Hash of what determines the library: source, compiler identity, flags, CasADi version."""
    digest = hashlib.sha256()
    for part in (source, compiler, _compiler_version(compiler), " ".join(FLAGS), ca.__version__):
        digest.update(part.encode())
        digest.update(b"\0")
    return digest.hexdigest()[:20]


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
        return Compiled(functions, "casadi", reason="no C compiler found (cc/gcc on PATH, or $CC)")
    start = time.perf_counter()
    source = generate_source(functions, with_jacobian)
    codegen_s = time.perf_counter() - start
    try:
        library, hit = shared_library(source, compiler)
    except (OSError, subprocess.CalledProcessError) as err:
        detail = getattr(err, "stderr", "") or str(err)
        warnings.warn(f"flexlab: compiling the model failed, using CasADi's evaluator: {detail}", stacklevel=2)
        return Compiled(functions, "casadi", reason=f"compiler failed: {str(detail)[:200]}")
    loaded = [ca.external(fn.name(), str(library)) for fn in functions]
    total = time.perf_counter() - start
    return Compiled(loaded, "compiled", library, hit, total,
                    timings={"codegen_s": codegen_s, "compile_and_load_s": total - codegen_s})


def shared_library(source: str, compiler: str) -> tuple[Path, bool]:
    """The cached shared library of C ``source`` (built now if the cache lacks it), and whether it was cached.

    Raises ``OSError`` / ``subprocess.CalledProcessError`` when the compiler fails.
    """
    library = cache_dir() / f"flexlab_{library_key(source, compiler)}.so"
    hit = library.exists()
    if not hit:
        _build(source, compiler, library)
    return library, hit


def _build(source: str, compiler: str, library: Path) -> None:
    """Compile into a temporary file beside ``library`` and rename it there (safe for concurrent runs)."""
    library.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=library.parent, prefix=".build-") as tmp:
        c_file, so_file = Path(tmp) / "model.c", Path(tmp) / "model.so"
        c_file.write_text(source)
        subprocess.run([compiler, *FLAGS, str(c_file), "-o", str(so_file), "-lm"],
                       check=True, capture_output=True, text=True)
        os.replace(so_file, library)


@functools.lru_cache(maxsize=None)
def _compiler_version(compiler: str) -> str:
    try:
        return subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return ""
