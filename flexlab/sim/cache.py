"""Shared libraries built from C sources with the system compiler, cached on disk.

A library is named by a hash of everything that decides its contents (every source, the compiler and
its version, the flags, CasADi's version): ``flexlab_<key>.so`` in :func:`cache_dir`, built in a
temporary folder and renamed into place (safe for concurrent runs), so a second run with the same
model loads it without compiling.  A compiler that fails, or a library that does not load, is a
:class:`BuildError` with a one-line message.

Flags: the CasADi-generated file is compiled with :data:`OPTIMISE` + :data:`COMMON_FLAGS`; flexlab's own
C (``flexlab/sim/c`` and its small generated headers) with :data:`WARNINGS` as well (it compiles
without a warning: tested); the objects are linked into one shared library.  No ``-ffast-math`` and no
contraction of multiply-adds: compiled code gives the numbers of CasADi's evaluator.

Debug builds: with ``FLEXLAB_DEBUG_BUILD=1`` the libraries are built with ``-g -O0`` (their own cache
entries), their sources are kept in ``flexlab_<key>.src/`` beside them, and each load prints both
paths to stderr (``gdb`` finds the sources there).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence, TypeVar

import casadi as ca

CACHE_ENV, DEBUG_ENV = "FLEXLAB_CACHE_DIR", "FLEXLAB_DEBUG_BUILD"
COMMON_FLAGS = ("-fPIC", "-ffp-contract=off")
OPTIMISE, DEBUG = ("-O3",), ("-g", "-O0")
WARNINGS = ("-Wall", "-Wextra")
T = TypeVar("T")


class BuildError(RuntimeError):
    """A library could not be built or loaded; the message is one line."""


@dataclass(frozen=True)
class Source:
    """One file of a library's build folder: ``.c`` files are compiled, headers only written."""

    name: str
    text: str
    ours: bool = True  # flexlab's C (compiled with WARNINGS), not CasADi's generated file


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


def debug_build() -> bool:
    return os.environ.get(DEBUG_ENV, "") not in ("", "0")


def flags(ours: bool) -> tuple[str, ...]:
    """Compiler flags of one source (the link adds ``-shared``)."""
    return (*(DEBUG if debug_build() else OPTIMISE), *COMMON_FLAGS, *(WARNINGS if ours else ()))


def library_key(sources: Sequence[Source], compiler: str) -> str:
    """Hash of what determines the library: sources, compiler identity, flags, CasADi version."""
    digest = hashlib.sha256()
    parts = [compiler, _compiler_version(compiler), " ".join(flags(True)), " ".join(flags(False)), ca.__version__]
    for source in sources:
        parts += [source.name, str(source.ours), source.text]
    for part in parts:
        digest.update(part.encode())
        digest.update(b"\0")
    return digest.hexdigest()[:20]


def load(sources: Sequence[Source], compiler: str, loader: Callable[[Path], T]) -> tuple[T, Path, bool]:
    """``loader(library)`` of the cached library of ``sources`` (built now if needed), its path, and whether
    the cache had it.  ``loader`` maps the file into the process and raises ``OSError`` or ``RuntimeError``
    if it cannot.  Raises :class:`BuildError`."""
    library = cache_dir() / f"flexlab_{library_key(sources, compiler)}.so"
    hit = library.is_file()
    if not hit:
        _build(sources, compiler, library)
    loaded, error = _try_load(loader, library)
    if error is not None:
        raise BuildError(f"the library {library} {error}")
    return loaded, library, hit


def _build(sources: Sequence[Source], compiler: str, library: Path) -> None:
    """Compile every ``.c`` (in parallel), link, and rename the library into place."""
    library.parent.mkdir(parents=True, exist_ok=True)
    if debug_build():
        folder = library.with_suffix(".src")
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir()
        context: contextlib.AbstractContextManager = contextlib.nullcontext(str(folder))
    else:
        context = tempfile.TemporaryDirectory(dir=library.parent, prefix=".build-")
    with context as tmp:
        folder = Path(tmp)
        for source in sources:
            (folder / source.name).write_text(source.text)
        compiled = [s for s in sources if s.name.endswith(".c")]
        jobs = [(s.name, [compiler, *flags(s.ours), "-c", s.name, "-o", f"{s.name}.o"]) for s in compiled]
        _run_all(jobs, folder)
        _run_all([("link", [compiler, "-shared", *(f"{s.name}.o" for s in compiled), "-o", "library.so", "-lm"])],
                 folder)
        built = folder / "library.so"
        if not built.is_file():
            raise BuildError(f"the C compiler {compiler} reported success but wrote no library")
        os.replace(built, library)


def _run_all(jobs: list[tuple[str, list[str]]], folder: Path) -> None:
    """Run the compiler commands at once, output to a log each; raise on the first that fails."""
    running = []
    for name, command in jobs:
        log = open(folder / f"{name}.log", "w+")
        try:
            running.append((name, command, log, subprocess.Popen(command, cwd=folder, stdout=log,
                                                                 stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)))
        except OSError as err:
            log.close()
            raise BuildError(f"the C compiler {command[0]} could not be run: {err}") from None
    failure = None
    for name, command, log, proc in running:
        code = proc.wait()
        log.seek(0)
        text = log.read()
        log.close()
        if code != 0 and failure is None:
            failure = f"{Path(command[0]).name} failed on {name} (exit {code}): {_first_error(text)}"
    if failure is not None:
        raise BuildError(failure)


def _first_error(log: str) -> str:
    """The compiler's first line that says error (else its first line, else nothing)."""
    lines = [line.strip() for line in log.splitlines() if line.strip()]
    return next((line for line in lines if "error" in line.lower()), lines[0] if lines else "no output")[:300]


def _try_load(loader: Callable[[Path], T], library: Path) -> tuple[T | None, str | None]:
    """(loaded, None), or (None, why not in one line)."""
    try:
        loaded = loader(library)
    except (OSError, RuntimeError) as err:
        return None, (f"could not be loaded: {_first_error(str(err))}")
    if debug_build():
        print(f"flexlab: debug build ({DEBUG_ENV}=1): {library}, sources in {library.with_suffix('.src')}",
              file=sys.stderr)
    return loaded, None


@functools.lru_cache(maxsize=None)
def _compiler_version(compiler: str) -> str:
    try:
        return subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return ""
