"""Shared libraries built from C sources with the system compiler, cached on disk, trusted before loading.

A library is named by a hash of everything that decides its contents (every source, the compiler and
its version, the flags, CasADi's version): ``flexlab_<key>.so`` in :func:`cache_dir`.  Beside it,
``flexlab_<key>.so.sha256`` holds the sha256 of the library's bytes, written when it was built.

Loading a library runs its code (its constructors run when it is mapped), so the cache is trusted as
ssh trusts ``~/.ssh`` (the trust model: docs/extending.md, "Who can make flexlab run code"):

- *The folders.*  The cache folder (and ``~/.cache/flexlab`` above the default one), the folders
  flexlab owns, are created 0700 whatever the umask, and before anything is loaded they must belong to
  you and have no group or other write bit.  Every folder above them must belong to you or to root and
  have no group or other write bit, unless it is sticky (``/tmp``: nobody may rename or delete there what
  another user made) -- OpenSSH's rule for ``authorized_keys`` (``safe_path``), walked up to ``/``, with
  the sticky exemption.  Otherwise :class:`UntrustedCache` refuses in one line that says how to fix it:
  flexlab neither repairs the modes (what a group member planted would stay) nor falls back to another
  folder (the one that was asked for would stay open, unnoticed).
- *The file.*  A library must be a regular file of yours with no group or other write bit (libraries are
  written 0700, digests and locks 0600); one that is not is never loaded, but rebuilt with a one-line
  log: inside a trusted folder only you (or root) can have put it there.
- *Integrity.*  Its bytes are hashed and compared with the digest before it is mapped: a truncated,
  zeroed or patched file is never loaded (a truncated library would kill the process with SIGBUS).
- *Identity.*  Every library exports ``flexlab_library_key()`` (``c/library_key.c``, compiled into each
  with ``-DNATIVE_KEY="<key>"``), called right after it is mapped and before anything else: a library
  that answers with another key (another valid flexlab library copied over this one, with its digest)
  is unmapped and rebuilt, never run.  This guards against mix-ups, not attacks: a hostile library's
  constructor has run by the time it could answer; the ownership and mode checks keep those out.

Writes are atomic: every file is made in a private build folder inside the cache folder (the compiler's
scratch files too: its ``TMPDIR``) and renamed into place, library first, then its digest, so a crash
leaves at most a hidden ``.build-*`` folder (removed by :func:`prune`) and never a partial file under a
library's name.  Concurrent builds of one library are serialised by a lock file (``flexlab_<key>.lock``).
flexlab replaces files only by rename, so a verified file does not change before it is mapped.  A
library that fails a check, or fails to load, is rebuilt once with a one-line log; if that fails too,
:class:`BuildError` says why in one line.  A cache folder that cannot be written (a full disk, a
read-only mount) is :class:`CacheError`, one line naming the folder and the cause.  (A process that has
already loaded a path keeps its copy: the dynamic loader does not map the same path twice.)

Flags: the CasADi-generated file is compiled with :data:`OPTIMISE` + :data:`COMMON_FLAGS`; flexlab's own
C (``flexlab/sim/c``) with :data:`WARNINGS` as well (it compiles without a warning: tested) and with the
model's numbers as ``-D`` definitions (:attr:`Source.defines`: sizes, names, index tables); the
objects are linked into one shared library.  No ``-ffast-math`` and no
contraction of multiply-adds: compiled code gives the numbers of CasADi's evaluator.
``-fno-semantic-interposition`` lets the compiler call (and inline) a function of the same library
directly instead of through the PLT (CasADi's helpers such as ``sq`` are not static); it changes no
number (the trajectories are bit-identical with and without it), and saved ~5 % of a BDF run.
:data:`NATIVE_TARGET` (``-march=native``, when the compiler accepts it) lets the compiler use this
machine's vector instructions (AVX2 here, for the Nordsieck array's updates and the solves); with
contraction off and no reassociation it changes no number either (tested: bit-identical trajectories),
and made a BDF search of the paper loop ~9 % faster on one core.  The machine it resolves to (the compiler's own
expansion of the flag) is part of the key, so a cache shared by two kinds of machine holds a library for
each and never loads one built for instructions the other lacks.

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
import ctypes
import errno
import fcntl
import functools
import hashlib
import logging
import os
import shlex
import shutil
import stat
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Sequence, TypeVar

import _ctypes
import casadi as ca

CACHE_ENV, DEBUG_ENV = "FLEXLAB_CACHE_DIR", "FLEXLAB_DEBUG_BUILD"
MAX_MB_ENV, MAX_AGE_ENV = "FLEXLAB_CACHE_MAX_MB", "FLEXLAB_CACHE_MAX_AGE_DAYS"
DEFAULT_MAX_MB, DEFAULT_MAX_AGE_DAYS = 256.0, 30.0
COMMON_FLAGS = ("-fPIC", "-ffp-contract=off", "-fno-semantic-interposition")
OPTIMISE, DEBUG = ("-O3",), ("-g", "-O0")
NATIVE_TARGET = "-march=native"  # optimised builds only, where the compiler accepts it (_native_target)
WARNINGS = ("-Wall", "-Wextra")
STALE_BUILD_S = 86400.0  # a temporary build folder older than this is left from a crashed build
KEY_FILE = Path(__file__).with_name("c") / "library_key.c"  # compiled into every library: its identity
KEY_FUNCTION = "flexlab_library_key"
FOLDER_MODE, LIBRARY_MODE, FILE_MODE = 0o700, 0o700, 0o600
# The errors of a full disk (a compiler reports them in their strerror words).
DISK_FULL = (errno.ENOSPC, errno.EDQUOT)
T = TypeVar("T")
log = logging.getLogger(__name__)


class BuildError(RuntimeError):
    """A library could not be built or loaded; the message is one line."""


class CacheError(BuildError):
    """The compile cache cannot be used (a full disk, a read-only folder, a file where the folder should
    be): the environment's fault, not the configuration's.  One line naming the folder and the cause."""


class UntrustedCache(CacheError):
    """Another user could write or replace the cache folder, so flexlab loads nothing from it; the
    message says how to fix it."""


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
        return [compiler, *flags(self.ours, compiler), *(f"-D{k}={v}" for k, v in self.defines), "-c", self.name,
                "-o", f"{self.name}.o"]


def cache_dir() -> Path:
    """Where compiled libraries live: ``$FLEXLAB_CACHE_DIR``, else ``~/.cache/flexlab/casadi``."""
    root = os.environ.get(CACHE_ENV)
    return Path(root) if root else Path.home() / ".cache" / "flexlab" / "casadi"


def owned_root() -> Path:
    """The topmost folder flexlab owns: ``$FLEXLAB_CACHE_DIR`` itself, else ``~/.cache/flexlab``."""
    return cache_dir() if os.environ.get(CACHE_ENV) else cache_dir().parent


def trusted_cache_dir() -> Path:
    """The cache folder, symlinks resolved, made (0700) if missing, after checking that no one else can
    write it or replace it (the module docstring).  Raises :class:`UntrustedCache`, or :class:`CacheError`
    if it cannot be made."""
    folder = cache_dir()
    try:
        make_private_folder(folder)
        real, top = Path(os.path.realpath(folder)), Path(os.path.realpath(owned_root()))
        owned = {p for p in (real, *real.parents) if p == top or top in p.parents} | {real}
        for path in (real, *real.parents):
            _check_folder(path, os.stat(path), real, owned=path in owned)
    except OSError as err:
        raise CacheError(disk_fault(folder, err)) from None
    return real


def make_private_folder(folder: Path) -> None:
    """Make ``folder`` and its missing parents 0700, whatever the umask (a folder that exists is left as it is)."""
    missing = []
    while not os.path.lexists(folder):
        missing.append(folder)
        folder = folder.parent
    for path in reversed(missing):
        with contextlib.suppress(FileExistsError):  # made meanwhile by another process: checked as any other
            os.mkdir(path, FOLDER_MODE)
            os.chmod(path, FOLDER_MODE)  # the umask may have taken bits, never added any


def _check_folder(path: Path, st: os.stat_result, cache: Path, owned: bool) -> None:
    """Raise :class:`UntrustedCache` if another user could write or replace ``path`` (a folder of the cache's
    chain; ``owned``: one of flexlab's own), :class:`CacheError` if the cache itself is not a folder."""
    me, writers = os.geteuid(), _writers(st.st_mode)
    if path == cache and not stat.S_ISDIR(st.st_mode):
        raise CacheError(f"the compile cache {cache} is not a folder: remove it or set ${CACHE_ENV} to a folder")
    if owned and st.st_uid != me:
        raise UntrustedCache(f"the compile cache {path} belongs to uid {st.st_uid}, not to you (uid {me}), and flexlab "
                             f"loads compiled code only from folders of yours: remove it, or set ${CACHE_ENV} to "
                             "a folder of your own")
    if owned and writers:
        raise UntrustedCache(f"the compile cache {path} is writable by {writers} (mode {stat.S_IMODE(st.st_mode):o}), "
                             f"and flexlab loads compiled code only from folders no one else can write: "
                             f"chmod 700 {shlex.quote(str(path))}")
    if not owned and st.st_uid not in (me, 0):
        raise UntrustedCache(f"the compile cache {cache} is inside {path}, which belongs to uid {st.st_uid} (neither you "
                             f"nor root), who could replace it: set ${CACHE_ENV} to a folder whose parents are yours "
                             "or root's")
    if not owned and writers and not st.st_mode & stat.S_ISVTX:
        raise UntrustedCache(f"the compile cache {cache} is inside {path}, writable by {writers} (mode "
                             f"{stat.S_IMODE(st.st_mode):o}), who could replace it: chmod go-w {shlex.quote(str(path))}, "
                             f"or set ${CACHE_ENV} to another folder")


def _writers(mode: int) -> str:
    """Who besides the owner may write: '', 'its group', 'others', 'its group and others'."""
    return " and ".join(w for bit, w in ((stat.S_IWGRP, "its group"), (stat.S_IWOTH, "others")) if mode & bit)


def disk_fault(folder: Path, err: OSError) -> str:
    """One line for an error writing the cache folder: the folder, the cause, what to do."""
    cause = (err.strerror or str(err)).lower()
    advice = "free some space there" if err.errno in DISK_FULL else "make it writable"
    return f"the compile cache {folder} cannot be written: {cause}; {advice}, or set ${CACHE_ENV} to another folder"


def find_compiler() -> str | None:
    """The C compiler to use: ``$CC`` if set (empty or missing means none), else cc or gcc on PATH."""
    if "CC" in os.environ:
        cc = os.environ["CC"].strip()
        return shutil.which(cc) if cc else None
    return shutil.which("cc") or shutil.which("gcc")


def no_compiler_reason() -> str:
    """Why :func:`find_compiler` found none, for a one-line message."""
    if "CC" not in os.environ:
        return "no C compiler was found (cc or gcc on PATH; or set $CC)"
    cc = os.environ["CC"].strip()
    return f"no C compiler: $CC = {cc!r} is not a program (not found, or not executable)" if cc else \
        "no C compiler: $CC is empty"


def debug_build() -> bool:
    """Is a debug build asked for (the debug variable set to anything but 0)?"""
    return os.environ.get(DEBUG_ENV, "") not in ("", "0")


def flags(ours: bool, compiler: str) -> tuple[str, ...]:
    """Compiler flags of one source (the link adds ``-shared``)."""
    target = () if debug_build() or not _native_target(compiler) else (NATIVE_TARGET,)
    return (*(DEBUG if debug_build() else OPTIMISE), *target, *COMMON_FLAGS, *(WARNINGS if ours else ()))


def library_key(sources: Sequence[Source], compiler: str) -> str:
    """Hash of what determines the library: sources (with :data:`KEY_FILE`), compiler identity, flags, the
    machine ``-march=native`` means, CasADi version."""
    digest = hashlib.sha256()
    parts = [compiler, _compiler_version(compiler), " ".join(flags(True, compiler)), " ".join(flags(False, compiler)),
             _native_target(compiler), ca.__version__, _key_text()]
    for source in sources:
        parts += [source.name, str(source.ours), source.text, *(f"{k}={v}" for k, v in source.defines)]
    for part in parts:
        digest.update(part.encode())
        digest.update(b"\0")
    return digest.hexdigest()[:20]


def key_source(key: str) -> Source:
    """The library's identity, compiled into it: ``flexlab_library_key()`` returns ``key``."""
    return Source(KEY_FILE.name, _key_text(), defines=(("NATIVE_KEY", f'"{key}"'),))


def load(sources: Sequence[Source], compiler: str, loader: Callable[[Path], T]) -> tuple[T, Path, bool]:
    """``loader(library)`` of the trusted, verified cached library of ``sources`` (built now if needed),
    its path, and whether the cache had it.  ``loader`` maps the file into the process (after flexlab has
    checked the library's identity) and raises ``OSError`` or ``RuntimeError`` if it cannot.  Raises
    :class:`BuildError` (:class:`CacheError` for the folder's faults)."""
    folder = trusted_cache_dir()
    key = library_key(sources, compiler)
    library = folder / f"flexlab_{key}.so"
    seen = _identity(library)
    try:
        problem = _problem(library)
        if problem is None:
            loaded, problem = _try_load(loader, library, key)
            if problem is None:
                return loaded, library, True
        with _locked(library):
            if _identity(library) != seen and _problem(library) is None:  # another process rebuilt it meanwhile
                loaded, error = _try_load(loader, library, key)
                if error is None:
                    return loaded, library, True
            if seen is not None:
                log.warning("flexlab: the cached library %s %s: not loaded; rebuilding it", library, problem)
            _build(sources, compiler, library, key)
            loaded, error = _try_load(loader, library, key)
            if error is not None:
                raise BuildError(f"the library just built ({library}) {error}")
            prune(folder, keep=library)
    except OSError as err:
        raise CacheError(disk_fault(folder, err)) from None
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


def _build(sources: Sequence[Source], compiler: str, library: Path, key: str) -> None:
    """Compile every ``.c`` (in parallel) with the library's identity, link, and rename the library and its
    digest into place (the library first: a crash between leaves it without its digest, rebuilt)."""
    sources = [*sources, key_source(key)]
    if debug_build():
        folder = library.with_suffix(".src")
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir(FOLDER_MODE)
        folder.chmod(FOLDER_MODE)
        context: contextlib.AbstractContextManager = contextlib.nullcontext(str(folder))
    else:
        context = tempfile.TemporaryDirectory(dir=library.parent, prefix=".build-")  # 0700
    with context as tmp:
        folder = Path(tmp)
        for source in sources:
            (folder / source.name).write_text(source.text)
        compiled = [s for s in sources if s.name.endswith(".c")]
        jobs = [(s.name, s.command(compiler)) for s in compiled]
        if debug_build():  # how each object was made, definitions included, to rebuild it by hand
            (folder / "commands.txt").write_text("".join(shlex.join(command) + "\n" for _, command in jobs))
        _run_all(jobs, folder)
        _run_all([("link", [compiler, "-shared", *(f"{s.name}.o" for s in compiled), "-o", "library.so", "-lm"])],
                 folder)
        built, digest = folder / "library.so", folder / "library.so.sha256"
        if not built.is_file():
            raise BuildError(f"the C compiler {compiler} reported success but wrote no library")
        os.chmod(built, LIBRARY_MODE)
        with open(built, "rb") as f:
            _write_private(digest, hashlib.file_digest(f, "sha256").hexdigest() + "\n")
        os.replace(built, library)
        os.replace(digest, _digest_path(library))


def _run_all(jobs: list[tuple[str, list[str]]], folder: Path) -> None:
    """Run the compiler commands at once in ``folder`` (their scratch files there too: ``TMPDIR``), their
    output read through a pipe (a full disk cannot swallow it); raise on the first that fails."""
    env = {**os.environ, "TMPDIR": str(folder)}
    running = []
    for name, command in jobs:
        try:
            running.append((name, command, subprocess.Popen(command, cwd=folder, env=env, stdout=subprocess.PIPE,
                                                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                                            text=True, errors="replace")))
        except OSError as err:
            for *_, proc in running:
                proc.kill()
                proc.communicate()
            raise BuildError(f"the C compiler {command[0]} could not be run: {err}") from None
    failure = None
    for name, command, proc in running:
        text = proc.communicate()[0]
        full = next((code for code in DISK_FULL if os.strerror(code) in text), None)
        if proc.returncode != 0 and full is not None:
            raise OSError(full, os.strerror(full))  # the compiler's words for the cache's disk
        if proc.returncode != 0 and failure is None:
            failure = f"{Path(command[0]).name} failed on {name} (exit {proc.returncode}): {_first_error(text)}"
    if failure is not None:
        raise BuildError(failure)


def _first_error(log: str) -> str:
    """The compiler's first line that says error (else its first line, else nothing)."""
    lines = [line.strip() for line in log.splitlines() if line.strip()]
    return next((line for line in lines if "error" in line.lower()), lines[0] if lines else "no output")[:300]


def _try_load(loader: Callable[[Path], T], library: Path, key: str) -> tuple[T | None, str | None]:
    """(loaded, None), or (None, why not in one line).  The library's identity is asked first, before
    ``loader`` or anything else calls into it; a library that is another one is unmapped again."""
    try:
        handle = ctypes.CDLL(str(library))
    except OSError as err:
        return None, f"could not be loaded: {_first_error(str(err))}"
    answer = _identify(handle)
    if answer != key:
        _ctypes.dlclose(handle._handle)  # so that the rebuilt file is mapped, not this one again
        return None, (f"does not identify itself ({KEY_FUNCTION} is missing)" if answer is None else
                      f"identifies itself as flexlab_{answer}.so (another library was copied over it)")
    try:
        loaded = loader(library)
    except (OSError, RuntimeError) as err:
        return None, f"could not be loaded: {_first_error(str(err))}"
    with contextlib.suppress(OSError):
        os.utime(_digest_path(library))  # its last use, for pruning
    if debug_build():
        print(f"flexlab: debug build ({DEBUG_ENV}=1): {library}, sources in {library.with_suffix('.src')}",
              file=sys.stderr)
    return loaded, None


def _identify(handle: ctypes.CDLL) -> str | None:
    """The key a mapped library says it was built under, or None if it does not say."""
    try:
        function = getattr(handle, KEY_FUNCTION)
    except AttributeError:
        return None
    function.restype, function.argtypes = ctypes.c_char_p, []
    return (function() or b"").decode(errors="replace")


def _problem(library: Path) -> str | None:
    """Why ``library`` must not be loaded, or None when it is a file of yours no one else can write and its
    bytes match its digest."""
    try:
        st = os.lstat(library)
    except FileNotFoundError:
        return "is missing"
    me, writers = os.geteuid(), _writers(st.st_mode)
    if not stat.S_ISREG(st.st_mode):
        return "is not a regular file"
    if st.st_uid != me:
        return f"belongs to uid {st.st_uid}, not to you (uid {me})"
    if writers:
        return f"is writable by {writers} (mode {stat.S_IMODE(st.st_mode):o})"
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


def _open_lock(library: Path) -> int:
    """The library's lock file, opened (created 0600; never through a link)."""
    return os.open(_lock_path(library), os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, FILE_MODE)


@contextlib.contextmanager
def _locked(library: Path) -> Iterator[None]:
    """Hold the library's build lock (a lock file beside it) for the block."""
    fd = _open_lock(library)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _remove_entry(library: Path) -> bool:
    """Delete a library with its digest, sources and lock, unless it is being built now."""
    fd = _open_lock(library)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            return False
        for path in (library, _digest_path(library), _lock_path(library)):
            with contextlib.suppress(OSError):
                path.unlink()
        shutil.rmtree(library.with_suffix(".src"), ignore_errors=True)
    finally:
        os.close(fd)
    return True


def _entry_bytes(library: Path) -> int:
    sources = library.with_suffix(".src")
    extra = sum(p.stat().st_size for p in sources.rglob("*") if p.is_file()) if sources.is_dir() else 0
    return library.stat().st_size + extra


def _write_private(path: Path, text: str) -> None:
    """Write a new file readable and writable by its owner only (0600, whatever the umask)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, FILE_MODE)
    with os.fdopen(fd, "w") as f:
        os.fchmod(fd, FILE_MODE)
        f.write(text)


def _env_float(name: str, default: float) -> float:
    value = os.environ.get(name, "").strip()
    try:
        return float(value) if value else default
    except ValueError:
        raise BuildError(f"${name} = {value!r} is not a number") from None


@functools.lru_cache(maxsize=None)
def _key_text() -> str:
    return KEY_FILE.read_text()


@functools.lru_cache(maxsize=None)
def _compiler_version(compiler: str) -> str:
    try:
        return subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return ""


@functools.lru_cache(maxsize=None)
def _native_target(compiler: str) -> str:
    """What :data:`NATIVE_TARGET` means to ``compiler`` on this machine (its verbose preprocessing of an empty
    file prints the flag expanded into the processor and its instruction sets), or "" if it refuses it."""
    try:
        run = subprocess.run([compiler, NATIVE_TARGET, "-v", "-E", "-x", "c", os.devnull], capture_output=True,
                             text=True, timeout=10, cwd="/")
    except (OSError, subprocess.SubprocessError):
        return ""
    return run.stdout + run.stderr if run.returncode == 0 else ""
