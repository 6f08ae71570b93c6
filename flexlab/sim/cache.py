"""Shared libraries built from C sources with the system compiler, cached on disk, verified before loading.

A library is named by a hash of everything that decides its contents (every source, the compiler and
its version, the flags, CasADi's version): ``flexlab_<key>.so`` in :func:`cache_dir`.  Beside it,
``flexlab_<key>.so.sha256`` holds the sha256 of the library's bytes, written when it was built.  Both
are written to a temporary file and renamed into place, so no reader sees half a file, and concurrent
builds of one library are serialised by a lock file (``flexlab_<key>.lock``).  Before a library is
mapped into the process (``ctypes.CDLL``, ``casadi.external``) its bytes are hashed and compared with
that digest: a truncated, zeroed or patched file is never loaded (a truncated library would kill the
process with SIGBUS).  flexlab replaces files only by rename, so a verified file does not change
before it is mapped.  A library that fails the check, or fails to load, is rebuilt once with a
one-line warning; if that fails too, :class:`BuildError` says why in one line.  (A process that has
already loaded a path keeps its copy: the dynamic loader does not map the same path twice.)

Flags: the CasADi-generated file is compiled with :data:`OPTIMISE` + :data:`COMMON_FLAGS`; flexlab's own
C (``flexlab/sim/c``) with :data:`WARNINGS` as well (it compiles without a warning: tested) and with the
model's numbers as ``-D`` definitions (:attr:`Source.defines`: sizes, names, index tables); the
objects are linked into one shared library.  No ``-ffast-math`` and no
contraction of multiply-adds: compiled code gives the numbers of CasADi's evaluator.
``-fno-semantic-interposition`` lets the compiler call (and inline) a function of the same library
directly instead of through the PLT (CasADi's helpers such as ``sq`` are not static); it changes no
number (the trajectories are bit-identical with and without it), and saved ~5 % of a BDF run.

Debug builds: with ``FLEXLAB_DEBUG_BUILD=1`` the libraries are built with ``-g -O0`` (their own cache
entries), their sources and compiler commands (``commands.txt``) are kept in ``flexlab_<key>.src/``
beside them, and each load prints both
paths to stderr (``gdb`` finds the sources there).

Pruning, after every build: libraries not loaded for ``FLEXLAB_CACHE_MAX_AGE_DAYS`` days (default 30)
are removed, then the least recently loaded ones while the cache holds more than
``FLEXLAB_CACHE_MAX_MB`` megabytes (default 256); the library just built stays.  A load touches the
digest file: its modification time is the library's last use.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Sequence, TypeVar

import casadi as ca

CACHE_ENV, DEBUG_ENV = "FLEXLAB_CACHE_DIR", "FLEXLAB_DEBUG_BUILD"
MAX_MB_ENV, MAX_AGE_ENV = "FLEXLAB_CACHE_MAX_MB", "FLEXLAB_CACHE_MAX_AGE_DAYS"
DEFAULT_MAX_MB, DEFAULT_MAX_AGE_DAYS = 256.0, 30.0
COMMON_FLAGS = ("-fPIC", "-ffp-contract=off", "-fno-semantic-interposition")
OPTIMISE, DEBUG = ("-O3",), ("-g", "-O0")
WARNINGS = ("-Wall", "-Wextra")
STALE_BUILD_S = 86400.0  # a temporary build folder older than this is left from a crashed build
T = TypeVar("T")


class BuildError(RuntimeError):
    """A library could not be built or loaded; the message is one line."""


@dataclass(frozen=True)
class Source:
    """One file of a library's build folder: ``.c`` files are compiled, headers only written."""

    name: str
    text: str
    ours: bool = True  # flexlab's C (compiled with WARNINGS), not CasADi's generated file
    # Compiled with -D<name>=<value> for each: the loop's numbers a fixed C file is built for.
    defines: tuple[tuple[str, str], ...] = ()

    def command(self, compiler: str) -> list[str]:
        """The compiler command that makes ``<name>.o`` in the build folder."""
        return [compiler, *flags(self.ours), *(f"-D{k}={v}" for k, v in self.defines), "-c", self.name,
                "-o", f"{self.name}.o"]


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
        parts += [source.name, str(source.ours), source.text, *(f"{k}={v}" for k, v in source.defines)]
    for part in parts:
        digest.update(part.encode())
        digest.update(b"\0")
    return digest.hexdigest()[:20]


def load(sources: Sequence[Source], compiler: str, loader: Callable[[Path], T]) -> tuple[T, Path, bool]:
    """``loader(library)`` of the verified cached library of ``sources`` (built now if needed), its path,
    and whether the cache had it.  ``loader`` maps the file into the process and raises ``OSError`` or
    ``RuntimeError`` if it cannot.  Raises :class:`BuildError`."""
    library = cache_dir() / f"flexlab_{library_key(sources, compiler)}.so"
    seen = _identity(library)
    problem = _problem(library)
    if problem is None:
        loaded, problem = _try_load(loader, library)
        if problem is None:
            return loaded, library, True
    try:
        with _locked(library):
            if _identity(library) != seen and _problem(library) is None:  # another process rebuilt it meanwhile
                loaded, error = _try_load(loader, library)
                if error is None:
                    return loaded, library, True
            if seen is not None:
                warnings.warn(f"flexlab: the cached library {library} {problem}; rebuilding it", stacklevel=3)
            _build(sources, compiler, library)
            loaded, error = _try_load(loader, library)
            if error is not None:
                raise BuildError(f"the library just built ({library}) {error}")
            prune(library.parent, keep=library)
    except OSError as err:
        raise BuildError(f"the compile cache {library.parent} cannot be written ({err.strerror or err})") from None
    return loaded, library, False


def prune(folder: Path, keep: Path | None = None, max_mb: float | None = None,
          max_age_days: float | None = None, now: float | None = None) -> list[Path]:
    """Remove libraries unused for ``max_age_days``, then the least recently used while the folder holds
    more than ``max_mb`` (defaults: the environment, see the module docstring); never ``keep``, nor one
    being built.  Also removes temporary build folders left by crashed builds.  Returns the removed."""
    max_mb = _env_float(MAX_MB_ENV, DEFAULT_MAX_MB) if max_mb is None else max_mb
    max_age_days = _env_float(MAX_AGE_ENV, DEFAULT_MAX_AGE_DAYS) if max_age_days is None else max_age_days
    now = time.time() if now is None else now
    for stale in folder.glob(".build-*"):
        with contextlib.suppress(OSError):
            if now - stale.stat().st_mtime > STALE_BUILD_S:
                shutil.rmtree(stale, ignore_errors=True)
    entries = []  # (last use, bytes, library), least recently used first
    for library in folder.glob("flexlab_*.so"):
        with contextlib.suppress(OSError):
            used = _digest_path(library).stat().st_mtime if _digest_path(library).exists() else library.stat().st_mtime
            entries.append((used, _entry_bytes(library), library))
    entries.sort()
    total, removed = sum(size for _, size, _ in entries), []
    for used, size, library in entries:
        too_old = now - used > max_age_days * 86400
        if library == keep or not (too_old or total > max_mb * 2**20):
            continue
        if _remove_entry(library):
            total -= size
            removed.append(library)
    return removed


def _build(sources: Sequence[Source], compiler: str, library: Path) -> None:
    """Compile every ``.c`` (in parallel), link, and rename the library and its digest into place."""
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
        jobs = [(s.name, s.command(compiler)) for s in compiled]
        if debug_build():  # how each object was made, definitions included, to rebuild it by hand
            (folder / "commands.txt").write_text("".join(" ".join(command) + "\n" for _, command in jobs))
        _run_all(jobs, folder)
        _run_all([("link", [compiler, "-shared", *(f"{s.name}.o" for s in compiled), "-o", "library.so", "-lm"])],
                 folder)
        built = folder / "library.so"
        if not built.is_file():
            raise BuildError(f"the C compiler {compiler} reported success but wrote no library")
        digest = hashlib.sha256(built.read_bytes()).hexdigest()
        os.replace(built, library)
        _write_atomic(_digest_path(library), digest + "\n")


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
    with contextlib.suppress(OSError):
        os.utime(_digest_path(library))  # its last use, for pruning
    if debug_build():
        print(f"flexlab: debug build ({DEBUG_ENV}=1): {library}, sources in {library.with_suffix('.src')}",
              file=sys.stderr)
    return loaded, None


def _problem(library: Path) -> str | None:
    """Why ``library`` must not be loaded, or None when its bytes match its digest."""
    if not library.is_file():
        return "is missing"
    try:
        expected = _digest_path(library).read_text().strip()
    except OSError:
        return "has no digest beside it"
    with open(library, "rb") as f:
        actual = hashlib.file_digest(f, "sha256").hexdigest()
    return None if actual == expected else "does not match its sha256 digest (truncated or modified)"


def _identity(path: Path) -> tuple[int, int, int] | None:
    try:
        st = path.stat()
    except OSError:
        return None
    return st.st_ino, st.st_mtime_ns, st.st_size


def _digest_path(library: Path) -> Path:
    return library.with_name(library.name + ".sha256")


def _lock_path(library: Path) -> Path:
    return library.with_suffix(".lock")


@contextlib.contextmanager
def _locked(library: Path) -> Iterator[None]:
    """Hold the library's build lock (a lock file beside it) for the block."""
    library.parent.mkdir(parents=True, exist_ok=True)
    with open(_lock_path(library), "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        yield


def _remove_entry(library: Path) -> bool:
    """Delete a library with its digest, sources and lock, unless it is being built now."""
    with open(_lock_path(library), "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            return False
        for path in (library, _digest_path(library), _lock_path(library)):
            with contextlib.suppress(OSError):
                path.unlink()
        shutil.rmtree(library.with_suffix(".src"), ignore_errors=True)
    return True


def _entry_bytes(library: Path) -> int:
    sources = library.with_suffix(".src")
    extra = sum(p.stat().st_size for p in sources.rglob("*") if p.is_file()) if sources.is_dir() else 0
    return library.stat().st_size + extra


def _write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}-")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.chmod(tmp, 0o644)  # readable as the library is (mkstemp makes it private)
    os.replace(tmp, path)


def _env_float(name: str, default: float) -> float:
    value = os.environ.get(name, "").strip()
    try:
        return float(value) if value else default
    except ValueError:
        raise BuildError(f"${name} = {value!r} is not a number") from None


@functools.lru_cache(maxsize=None)
def _compiler_version(compiler: str) -> str:
    try:
        return subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return ""
