"""The compile cache: a library is loaded only from folders no one else can write, only if it is a file of
yours that matches its digest and says it is the library asked for; anything else is refused or rebuilt,
never run.  Files are private whatever the umask and written atomically; a full disk, a read-only cache
and a missing or failing compiler are one line each.

"Another user" is simulated with chown to uid 12345 (these tests run as root where they need it) and
with group- or other-writable modes; a full disk and a read-only cache are real tmpfs mounts where the
machine allows it (root), and a simulated ENOSPC otherwise."""

from __future__ import annotations

import ctypes
import errno
import fcntl
import hashlib
import logging
import os
import shutil
import signal
import stat
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from flexlab.config import ConfigError
from flexlab.metrics import compute_metrics
from flexlab.sim import build_closed_loop
from flexlab.sim.cache import (CACHE_ENV, DEBUG_ENV, KEY_FILE, MAX_MB_ENV, CacheError, Source, UntrustedCache,
                               find_compiler, flags, key_source, library_key, load, make_private_folder, prune)
from flexlab.sim.integrate import Simulator

from tests.support.cli import run_flexlab
from tests.support.configs import paper_config
from tests.support.disk import tmpfs

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")
PAPER_MAX_ABS_S1_FINAL = 0.10762  # the paper run's final-window max |s1|
C_TESTS = Path(__file__).resolve().parents[1] / "support" / "c"
ONE = Source("one.c", (C_TESTS / "one.c").read_text())
OTHER_UID = 12345  # "another user": root can chown to any uid
as_root = pytest.mark.skipif(os.geteuid() != 0, reason="chown to another uid needs root")
SHORT = ("sim.T=2", "metrics.final_window_s=1", "run.figures=false")


def patch_one_double(data: bytes) -> bytes:
    """The library with one of its double constants changed by 1 %.

    The model's numbers are runtime parameters (inputs, not constants), so the constants left
    in the library are the drivers' and CasADi's (e.g. BDF's 0.1, the 4 of a generated helper);
    the first of these that occurs exactly once is patched.
    """
    for value in (0.1, 0.25, 1.5, 4.0, 3.0):
        old = struct.pack("<d", value)
        if data.count(old) == 1:
            return data.replace(old, struct.pack("<d", value * 1.01))
    raise AssertionError("no double constant occurs exactly once in the library")


CORRUPTIONS = {
    "truncated": lambda data: data[: len(data) // 2],
    "zeroed": lambda data: bytes(len(data)),
    "random_bytes": lambda data: np.random.default_rng(0).bytes(len(data)),
    "one_double_patched": patch_one_double,
}


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    """A cache with the paper loop's bdf library and its CasADi (cvodes) library, and their paths."""
    folder = tmp_path_factory.mktemp("pristine")
    libraries = {}
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv(CACHE_ENV, str(folder))
        for integrator in ("bdf", "cvodes"):
            cfg = paper_config(f"sim.integrator={integrator}")
            libraries[integrator] = Simulator(build_closed_loop(cfg), cfg.sim).compiled.library
    return folder, libraries


@pytest.fixture
def cache(pristine, tmp_path, monkeypatch):
    """A copy of the pristine cache at a path this process has not loaded from, set as the cache."""
    folder, libraries = pristine
    copy = tmp_path / "cache"
    shutil.copytree(folder, copy)
    monkeypatch.setenv(CACHE_ENV, str(copy))
    return {name: copy / library.name for name, library in libraries.items()}


@pytest.fixture
def rebuilt(caplog):
    """The cache's one-line notices of libraries not loaded but rebuilt."""
    caplog.set_level(logging.WARNING, logger="flexlab.sim.cache")
    return lambda: [r.getMessage() for r in caplog.records if r.name == "flexlab.sim.cache"]


def paper_run(integrator: str, *overrides: str) -> tuple[Simulator, float]:
    cfg = paper_config(f"sim.integrator={integrator}", *overrides)
    sim = Simulator(build_closed_loop(cfg), cfg.sim)
    return sim, compute_metrics(sim.run(), cfg, sim.loop.layout)["max_abs_s1_final"]


def digest_of(library) -> str:
    return hashlib.sha256(library.read_bytes()).hexdigest()


def digest_path(library: Path) -> Path:
    return library.with_name(library.name + ".sha256")


def load_one() -> tuple[int, Path, bool]:
    """Load (building if need be) the smallest library: (what its function returns, its path, cache hit)."""
    handle, library, hit = load([ONE], find_compiler(), lambda path: ctypes.CDLL(str(path)))
    return handle.flexlab_one(), library, hit


def one_library(folder: Path) -> Path:
    """Where the cache folder ``folder`` keeps :data:`ONE`'s library."""
    return folder / f"flexlab_{library_key([ONE], find_compiler())}.so"


def private_folder(path: Path) -> Path:
    """``path`` made as flexlab makes a cache folder: itself and its missing parents 0700."""
    make_private_folder(path)
    return path


@pytest.fixture
def planted(tmp_path, monkeypatch):
    """plant(library): a library whose constructor writes a marker when mapped, put at ``library`` with a
    matching digest and answering to its key, owned by another user (where root can chown).  Returns the
    marker file, which exists only if the planted library ran."""
    marker = tmp_path / "the-planted-library-ran"
    monkeypatch.setenv("FLEXLAB_TEST_PLANTED", str(marker))

    def plant(library: Path, owner: int | None = OTHER_UID, key: bool = True) -> Path:
        key_define = [f'-DNATIVE_KEY="{library.stem.removeprefix("flexlab_")}"'] if key else []
        subprocess.run([find_compiler(), "-shared", "-fPIC", *key_define, str(C_TESTS / "planted.c"), "-o",
                        str(library)], check=True)
        digest_path(library).write_text(digest_of(library) + "\n")
        if owner is not None and os.geteuid() == 0:
            os.chown(library, owner, -1)
        return marker

    return plant


def test_a_planted_library_runs_when_mapped(tmp_path, planted):
    """The control of every test below: mapped, the planted library leaves its marker."""
    marker = planted(tmp_path / "flexlab_0123.so", owner=None)
    subprocess.run([sys.executable, "-c", f"import ctypes; ctypes.CDLL({str(tmp_path / 'flexlab_0123.so')!r})"],
                   check=True)
    assert marker.read_text() == "the planted library ran\n"


def group_writable(cache: Path):
    cache.chmod(0o770)
    return rf"the compile cache {cache} is writable by its group \(mode 770\).*: chmod 700 {cache}$"


def other_writable(cache: Path):
    cache.chmod(0o702)
    return rf"the compile cache {cache} is writable by others \(mode 702\).*: chmod 700 {cache}$"


def owned_by_another(cache: Path):
    os.chown(cache, OTHER_UID, -1)
    return rf"the compile cache {cache} belongs to uid {OTHER_UID}, not to you \(uid 0\).*set \${CACHE_ENV}"


def parent_group_writable(cache: Path):
    cache.parent.chmod(0o775)
    return (rf"the compile cache {cache} is inside {cache.parent}, writable by its group \(mode 775\), who could "
            rf"replace it: chmod go-w {cache.parent}")


def parent_owned_by_another(cache: Path):
    os.chown(cache.parent, OTHER_UID, -1)
    return rf"the compile cache {cache} is inside {cache.parent}, which belongs to uid {OTHER_UID} \(neither you nor root\)"


@pytest.mark.parametrize("fault", [group_writable, other_writable, pytest.param(owned_by_another, marks=as_root),
                                   parent_group_writable, pytest.param(parent_owned_by_another, marks=as_root)])
def test_a_cache_folder_others_could_write_is_refused_before_anything_is_loaded(tmp_path, monkeypatch, planted,
                                                                                 fault):
    cache = private_folder(tmp_path / "parent" / "cache")
    monkeypatch.setenv(CACHE_ENV, str(cache))
    marker = planted(one_library(cache))  # with its digest and the right key: only the folder check stops it
    expected = fault(cache)
    with pytest.raises(UntrustedCache, match=expected) as err:
        load_one()
    assert "\n" not in str(err.value) and not marker.exists()


@as_root
def test_once_the_folder_is_fixed_as_told_the_planted_library_is_replaced_unrun(tmp_path, monkeypatch, planted,
                                                                                 rebuilt):
    cache = private_folder(tmp_path / "cache")
    monkeypatch.setenv(CACHE_ENV, str(cache))
    library = one_library(cache)
    marker = planted(library)
    group_writable(cache)
    with pytest.raises(UntrustedCache):
        load_one()
    subprocess.run(["chmod", "700", str(cache)], check=True)  # what the message says to run
    assert load_one() == (1, library, False)
    assert not marker.exists() and library.stat().st_uid == 0
    assert rebuilt() == [f"flexlab: the cached library {library} belongs to uid {OTHER_UID}, not to you (uid 0): "
                         "not loaded; rebuilding it"]


def test_a_sticky_world_writable_parent_like_tmp_is_accepted(tmp_path, monkeypatch):
    """Nobody may rename or delete what another user made in a sticky folder: it cannot replace the cache."""
    cache = private_folder(tmp_path / "shared" / "cache")
    cache.parent.chmod(0o1777)
    monkeypatch.setenv(CACHE_ENV, str(cache))
    assert load_one()[0] == 1
    cache.parent.chmod(0o777)  # the same without the sticky bit: anyone could swap the cache folder
    with pytest.raises(UntrustedCache, match="writable by its group and others"):
        load_one()


def file_of_another_user(library: Path):
    os.chown(library, OTHER_UID, -1)
    return f"belongs to uid {OTHER_UID}, not to you (uid 0)"


def file_group_writable(library: Path):
    library.chmod(0o720)
    return "is writable by its group (mode 720)"


def file_a_link(library: Path):
    elsewhere = library.with_name("elsewhere.so")
    library.rename(elsewhere)
    library.symlink_to(elsewhere)
    return "is not a regular file"


@pytest.mark.parametrize("fault", [pytest.param(file_of_another_user, marks=as_root), file_group_writable,
                                   file_a_link])
def test_a_library_file_others_could_have_written_is_rebuilt_never_run(tmp_path, monkeypatch, planted, rebuilt,
                                                                        fault):
    cache = private_folder(tmp_path / "cache")
    monkeypatch.setenv(CACHE_ENV, str(cache))
    library = one_library(cache)
    marker = planted(library, owner=None)  # yours, with its digest and key, until the fault
    why = fault(library)
    assert load_one() == (1, library, False)
    assert not marker.exists()
    assert rebuilt() == [f"flexlab: the cached library {library} {why}: not loaded; rebuilding it"]
    st = library.lstat()
    assert stat.S_ISREG(st.st_mode) and st.st_uid == os.geteuid() and stat.S_IMODE(st.st_mode) == 0o700


@pytest.mark.slow
@pytest.mark.parametrize("wanted,copied", [("cvodes", "bdf"), ("bdf", "cvodes")])
def test_another_valid_library_copied_over_with_its_digest_is_rebuilt_not_run(cache, rebuilt, wanted, copied):
    library, other = cache[wanted], cache[copied]
    shutil.copy2(other, library)
    shutil.copy2(digest_path(other), digest_path(library))  # the digest matches: only the identity tells
    sim, tracking = paper_run(wanted)
    assert sim.backend == "compiled" and not sim.compiled.cache_hit
    assert tracking == pytest.approx(PAPER_MAX_ABS_S1_FINAL, abs=5e-6)
    assert rebuilt() == [f"flexlab: the cached library {library} identifies itself as {other.name} (another "
                         "library was copied over it): not loaded; rebuilding it"]
    assert library.read_bytes() != other.read_bytes() and digest_path(library).read_text().strip() == digest_of(library)


def test_a_library_that_does_not_identify_itself_is_rebuilt_but_its_constructor_ran(tmp_path, monkeypatch, planted,
                                                                                    rebuilt):
    """The identity is asked after mapping: it catches a mix-up; a hostile library is kept out only by the
    ownership and mode checks, before mapping (the tests above) -- as the docs say."""
    cache = private_folder(tmp_path / "cache")
    monkeypatch.setenv(CACHE_ENV, str(cache))
    library = one_library(cache)
    marker = planted(library, owner=None, key=False)
    assert load_one() == (1, library, False)
    assert rebuilt() == [f"flexlab: the cached library {library} does not identify itself (flexlab_library_key is "
                         "missing): not loaded; rebuilding it"]
    assert marker.exists()


def test_the_identity_source_compiles_without_a_warning(tmp_path):
    source = key_source("0123456789abcdef0123")
    (tmp_path / source.name).write_text(source.text)
    assert source.name == KEY_FILE.name and {"-Wall", "-Wextra"} <= set(flags(True, find_compiler()))
    proc = subprocess.run(source.command(find_compiler()), cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout + proc.stderr == ""
    subprocess.run([find_compiler(), "-shared", f"{source.name}.o", "-o", "key.so"], cwd=tmp_path, check=True)
    function = ctypes.CDLL(str(tmp_path / "key.so")).flexlab_library_key
    function.restype = ctypes.c_char_p
    assert function() == b"0123456789abcdef0123"


def test_folders_and_files_are_private_whatever_the_umask(tmp_path, monkeypatch):
    cache = tmp_path / "a" / "b" / "cache"  # three folders flexlab makes
    monkeypatch.setenv(CACHE_ENV, str(cache))
    previous = os.umask(0o002)
    try:
        _, library, _ = load_one()
        monkeypatch.setenv(DEBUG_ENV, "1")
        _, debug_library, _ = load_one()
    finally:
        os.umask(previous)
    modes = {path.relative_to(tmp_path).as_posix(): stat.S_IMODE(path.stat().st_mode)
             for path in [tmp_path / "a", tmp_path / "a" / "b", *sorted(cache.rglob("*")), cache]}
    sources = debug_library.with_suffix(".src")
    for path in (tmp_path / "a", tmp_path / "a" / "b", cache, sources):
        assert modes.pop(path.relative_to(tmp_path).as_posix()) == 0o700, path
    for path in (library, debug_library):
        assert modes.pop(path.relative_to(tmp_path).as_posix()) == 0o700, path
    for path in (digest_path(library), digest_path(debug_library), library.with_suffix(".lock"),
                 debug_library.with_suffix(".lock")):
        assert modes.pop(path.relative_to(tmp_path).as_posix()) == 0o600, path
    assert set(modes) == {p.relative_to(tmp_path).as_posix() for p in sources.iterdir()}  # inside a 0700 folder


def test_the_default_cache_folder_chain_is_private_and_checked(tmp_path, monkeypatch):
    home = tmp_path / "home"
    home.mkdir(mode=0o755)
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.delenv(CACHE_ENV, raising=False)
    _, library, _ = load_one()
    assert library.parent == home / ".cache" / "flexlab" / "casadi"
    for folder in (home / ".cache", home / ".cache" / "flexlab", library.parent):
        assert stat.S_IMODE(folder.stat().st_mode) == 0o700, folder
    (home / ".cache" / "flexlab").chmod(0o775)  # flexlab's own folder above the cache, shared with a group
    with pytest.raises(UntrustedCache, match=f"the compile cache {home}/.cache/flexlab is writable by its group"):
        load_one()


# The real compiler, except that with $READY set it links half a library and hangs, to be killed there.
HALF_LINKER = """out=""; prev=""; link=""
for a in "$@"; do [ "$prev" = "-o" ] && out="$a"; [ "$a" = "-shared" ] && link=1; prev="$a"; done
if [ -n "$link" ] && [ -n "$READY" ]; then head -c 4096 /dev/zero > "$out"; touch "$READY"; exec sleep 600; fi
exec {cc} "$@"
"""


def test_a_build_killed_while_linking_leaves_no_library_behind(tmp_path, monkeypatch, rebuilt):
    """A real crash (SIGKILL) with a half-written library: it is in the hidden build folder, never under
    the library's name; the next load builds afresh, and the build folder is pruned once stale."""
    cache = tmp_path / "cache"
    ready = tmp_path / "linking"
    monkeypatch.setenv(CACHE_ENV, str(cache))
    monkeypatch.setenv("CC", fake_compiler(tmp_path, HALF_LINKER.format(cc=find_compiler())))
    code = ("import ctypes; from pathlib import Path; from flexlab.sim.cache import Source, find_compiler, load; "
            f"load([Source('one.c', Path({str(C_TESTS / 'one.c')!r}).read_text())], find_compiler(), "
            "lambda path: ctypes.CDLL(str(path)))")  # load_one(), in a process of its own
    proc = subprocess.Popen([sys.executable, "-c", code], env={**os.environ, "READY": str(ready)},
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not ready.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert ready.exists(), "the build never reached its link"
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    leftovers = sorted(p.name for p in cache.iterdir())
    assert [name for name in leftovers if not name.startswith(".build-")] == [one_library(cache).with_suffix(".lock").name]
    (build,) = [cache / name for name in leftovers if name.startswith(".build-")]
    assert (build / "library.so").stat().st_size == 4096  # the half library, where no load looks
    assert load_one() == (1, one_library(cache), False) and rebuilt() == []
    os.utime(build, (time.time() - 2 * 86400,) * 2)
    prune(cache)
    assert not build.exists()


class Crash(BaseException):
    """A simulated crash: no handler of flexlab catches it."""


def test_a_crash_between_the_library_and_its_digest_never_loads_an_unverified_library(tmp_path, monkeypatch,
                                                                                     rebuilt):
    """A simulated crash (an exception in os.replace) after the library was renamed into place, before
    its digest: the next load finds a library without a digest and rebuilds it."""
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    real_replace = os.replace

    def crash_at_digest(src, dst):
        if str(dst).endswith(".sha256"):
            raise Crash
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", crash_at_digest)
    with pytest.raises(Crash):
        load_one()
    monkeypatch.setattr(os, "replace", real_replace)
    library = one_library(tmp_path / "cache")
    assert library.exists() and not digest_path(library).exists()
    assert load_one() == (1, library, False)
    assert rebuilt() == [f"flexlab: the cached library {library} has no digest beside it: not loaded; rebuilding it"]


def full_disk_line(cache: Path) -> str:
    return (f"the compile cache {cache} cannot be written: no space left on device; free some space there, or set "
            f"${CACHE_ENV} to another folder")


@pytest.mark.slow
def test_a_cache_on_a_full_disk_is_one_line_naming_the_folder(tmp_path, monkeypatch, caplog):
    """A real 160 kB tmpfs, as in the report: the sources do not fit."""
    with tmpfs(tmp_path / "disk", "160k") as disk:
        cache = disk / "cache"
        monkeypatch.setenv(CACHE_ENV, str(cache))
        with pytest.raises(CacheError) as err:
            paper_run("bdf", *SHORT)
        assert str(err.value) == full_disk_line(cache)
        assert [p.name for p in cache.iterdir() if not p.name.endswith(".lock")] == []  # nothing half-written
        caplog.set_level(logging.WARNING, logger="flexlab.sim.compile")
        sim, _ = paper_run("cvodes", *SHORT)  # CasADi's evaluator runs it instead, with a line saying why
        assert sim.backend == "casadi" and sim.compiled.reason == full_disk_line(cache)
        assert [r.getMessage() for r in caplog.records] == [
            f"flexlab: compiling the model failed, using CasADi's evaluator: {full_disk_line(cache)}"]
        proc = run_flexlab("+experiment=paper", "sim.integrator=bdf", *SHORT, "run.progress=false",  # stderr: one line
                           run_dir=tmp_path / "run")
    assert proc.returncode == 2 and proc.stderr.strip().splitlines() == [f"flexlab: {full_disk_line(cache)}"]


# Fills the disk under $BALLAST before each compilation, then runs the real compiler: it meets a full disk.
# Notes the folder it was given for its scratch files ($TMPDIR) in $SCRATCH.
DISK_FILLER = """case " $* " in *" -c "*) echo "$TMPDIR" >> "$SCRATCH"; cat /dev/zero >> "$BALLAST" 2>/dev/null;; esac
exec {cc} "$@"
"""


def test_a_compiler_that_meets_a_full_disk_is_the_same_line(tmp_path, monkeypatch):
    """A real tmpfs that the sources fit on, filled before the compiler runs: its own words
    ("No space left on device") become the cache's line, not a compiler failure.  Its scratch files go
    to the build's folder on that disk, so a full disk is always the cache's, never /tmp's."""
    with tmpfs(tmp_path / "disk", "8m") as disk:
        cache = disk / "cache"
        monkeypatch.setenv(CACHE_ENV, str(cache))
        monkeypatch.setenv("BALLAST", str(disk / "ballast"))
        monkeypatch.setenv("SCRATCH", str(tmp_path / "scratch"))
        monkeypatch.setenv("CC", fake_compiler(tmp_path, DISK_FILLER.format(cc=find_compiler())))
        with pytest.raises(CacheError) as err:
            load_one()
        assert str(err.value) == full_disk_line(cache)
        assert [p.name for p in cache.iterdir() if not p.name.endswith(".lock")] == []
    scratch = (tmp_path / "scratch").read_text().split()
    assert len(scratch) == 2 and all(Path(s).parent == cache and Path(s).name.startswith(".build-") for s in scratch)


def test_a_full_disk_simulated_where_no_tmpfs_can_be_mounted(tmp_path, monkeypatch):
    """ENOSPC from a monkeypatched write (runs on any machine)."""
    cache = tmp_path / "cache"
    monkeypatch.setenv(CACHE_ENV, str(cache))

    def full(self, *args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))

    monkeypatch.setattr(Path, "write_text", full)
    with pytest.raises(CacheError) as err:
        load_one()
    assert str(err.value) == full_disk_line(cache)
    assert [p.name for p in cache.iterdir() if not p.name.endswith(".lock")] == []


def test_a_read_only_cache_serves_what_it_has_and_says_why_it_cannot_build(tmp_path, monkeypatch):
    with tmpfs(tmp_path / "disk", "4m") as disk:
        cache = disk / "cache"
        monkeypatch.setenv(CACHE_ENV, str(cache))
        assert load_one()[2] is False
        subprocess.run(["mount", "-o", "remount,ro", str(disk)], check=True)
        assert load_one()[2] is True  # a hit writes nothing
        monkeypatch.setenv(DEBUG_ENV, "1")  # another library: it would have to be built
        with pytest.raises(CacheError) as err:
            load_one()
    assert str(err.value) == (f"the compile cache {cache} cannot be written: read-only file system; make it "
                              f"writable, or set ${CACHE_ENV} to another folder")


@pytest.mark.slow
def test_the_command_line_refuses_a_planted_paper_library_in_one_line(cache, planted, tmp_path):
    """The report's case: a group-writable cache (umask 002) in which a group member planted the paper
    model's library with a matching digest."""
    library = cache["cvodes"]
    marker = planted(library)
    library.parent.chmod(0o775)
    proc = run_flexlab("+experiment=paper", run_dir=tmp_path / "run")
    assert proc.returncode == 2 and not marker.exists()
    assert proc.stderr.strip().splitlines() == [
        f"flexlab: the compile cache {library.parent} is writable by its group (mode 775), and flexlab loads compiled "
        f"code only from folders no one else can write: chmod 700 {library.parent}"]


@pytest.mark.slow
@pytest.mark.parametrize("integrator", ["bdf", "cvodes"])
@pytest.mark.parametrize("corruption", sorted(CORRUPTIONS))
def test_a_corrupted_library_is_rebuilt_before_it_is_loaded(cache, rebuilt, integrator, corruption):
    library = cache[integrator]
    library.write_bytes(CORRUPTIONS[corruption](library.read_bytes()))
    sim, tracking = paper_run(integrator)
    assert rebuilt() == [f"flexlab: the cached library {library} does not match its sha256 digest (truncated or "
                         "modified): not loaded; rebuilding it"]
    assert sim.backend == "compiled" and not sim.compiled.cache_hit
    assert tracking == pytest.approx(PAPER_MAX_ABS_S1_FINAL, abs=5e-6)
    assert digest_path(library).read_text().strip() == digest_of(library)


def test_a_truncated_library_would_kill_the_process_that_loads_it(cache, tmp_path):
    """Why the digest is checked first: mapping a truncated library is a SIGBUS, not an exception."""
    truncated = tmp_path / "truncated.so"
    truncated.write_bytes(CORRUPTIONS["truncated"](cache["bdf"].read_bytes()))
    proc = subprocess.run([sys.executable, "-c", f"import ctypes; ctypes.CDLL({str(truncated)!r})"],
                          capture_output=True)
    assert proc.returncode == -signal.SIGBUS


@pytest.mark.slow
def test_a_library_without_its_digest_is_rebuilt(cache, rebuilt):
    digest_path(cache["bdf"]).unlink()
    sim, tracking = paper_run("bdf")
    assert rebuilt() == [f"flexlab: the cached library {cache['bdf']} has no digest beside it: not loaded; "
                         "rebuilding it"]
    assert not sim.compiled.cache_hit and tracking == pytest.approx(PAPER_MAX_ABS_S1_FINAL, abs=5e-6)


@pytest.mark.slow
def test_a_verified_library_that_fails_to_load_is_rebuilt(cache, rebuilt):
    library = cache["cvodes"]
    library.write_bytes(b"not a shared library")
    digest_path(library).write_text(digest_of(library))  # the digest matches: loading fails
    sim, tracking = paper_run("cvodes")
    assert len(rebuilt()) == 1 and "could not be loaded" in rebuilt()[0] and rebuilt()[0].endswith("rebuilding it")
    assert sim.backend == "compiled" and tracking == pytest.approx(PAPER_MAX_ABS_S1_FINAL, abs=5e-6)


@pytest.fixture
def empty_cache(tmp_path, monkeypatch):
    """A private cache folder that does not exist yet."""
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    return tmp_path / "cache"


def fake_compiler(tmp_path, body: str) -> str:
    script = tmp_path / "cc"
    script.write_text("#!/bin/sh\n" + body)
    script.chmod(0o755)
    return str(script)


# Compiles nothing; "links" by writing text where the library should be.
GARBAGE_LINKER = 'out=""; prev=""; for a in "$@"; do [ "$prev" = "-o" ] && out="$a"; prev="$a"; done\n' \
                 'echo "garbage, not ELF" > "$out"\n'


@pytest.mark.slow
def test_a_library_that_does_not_load_even_rebuilt_is_one_clear_error(empty_cache, tmp_path, monkeypatch, rebuilt):
    monkeypatch.setenv("CC", fake_compiler(tmp_path, GARBAGE_LINKER))
    with pytest.raises(ConfigError) as first:  # built now: fails at once, nothing to rebuild
        paper_run("bdf")
    assert rebuilt() == []
    with pytest.raises(ConfigError) as again:
        paper_run("bdf")  # the cached one: rebuilt once, then the error
    assert len(rebuilt()) == 1 and "could not be loaded" in rebuilt()[0]
    for err in (first, again):
        assert err.value.key == "sim.integrator" and "\n" not in str(err.value)
        assert "the library just built" in str(err.value) and "could not be loaded" in str(err.value)


def test_a_failing_compiler_is_one_line_naming_the_integrator(empty_cache, tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "false")
    with pytest.raises(ConfigError) as err:
        paper_run("bdf")
    assert err.value.key == "sim.integrator" and err.value.value == "bdf"
    assert "building it failed: false failed" in str(err.value) and "\n" not in str(err.value)
    monkeypatch.setenv("CC", fake_compiler(tmp_path, "echo 'In file: garbage \x01'; echo 'fatal error: no C here' >&2; "
                                                     "echo 'more noise'; exit 1\n"))
    with pytest.raises(ConfigError, match="fatal error: no C here$"):
        paper_run("bdf")


@pytest.mark.slow
def test_a_missing_compiler_is_one_line(empty_cache, tmp_path, monkeypatch, caplog):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    reason = f"no C compiler: $CC = '{tmp_path / 'no-such-cc'}' is not a program (not found, or not executable)"
    with pytest.raises(ConfigError) as err:
        paper_run("bdf")
    assert str(err.value) == (f"sim.integrator = 'bdf' is invalid: the bdf integrator runs only as compiled C, and "
                              f"{reason}; use sim.integrator = cvodes (CasADi's evaluator works without a compiler)")
    caplog.set_level(logging.WARNING, logger="flexlab.sim.compile")
    sim, _ = paper_run("cvodes", *SHORT)
    assert sim.backend == "casadi" and sim.compiled.reason == reason
    assert [r.getMessage() for r in caplog.records] == [
        f"flexlab: {reason}; using CasADi's evaluator (slower, the same numbers)"]
    proc = run_flexlab("+experiment=paper", "sim.integrator=bdf", *SHORT, run_dir=tmp_path / "run")
    assert proc.returncode == 2 and proc.stderr.strip().splitlines() == [
        f"flexlab: invalid configuration: {err.value}"]


def test_a_cache_path_that_is_a_file_is_one_line(tmp_path, monkeypatch):
    (tmp_path / "not_a_folder").write_text("")
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "not_a_folder"))
    line = f"the compile cache {tmp_path / 'not_a_folder'} is not a folder: remove it or set ${CACHE_ENV} to a folder"
    with pytest.raises(CacheError) as err:
        paper_run("bdf")
    assert str(err.value) == line
    sim, tracking = paper_run("cvodes")
    assert sim.backend == "casadi" and sim.compiled.reason == line
    assert tracking == pytest.approx(PAPER_MAX_ABS_S1_FINAL, abs=5e-6)


@pytest.mark.slow
def test_the_command_line_prints_a_failing_compiler_in_one_line(empty_cache, tmp_path, monkeypatch):
    monkeypatch.setenv("CC", fake_compiler(tmp_path, "echo 'cc1: error: garbage option' >&2; exit 4\n"))
    proc = run_flexlab("+experiment=paper", "sim.integrator=bdf", "run.publish_dir=null", run_dir=tmp_path / "run")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "flexlab: invalid configuration: sim.integrator = 'bdf' is invalid: the bdf integrator runs only as "
        "compiled C, and building it failed: cc failed on flexlab_model.c (exit 4): cc1: error: garbage option"]


def test_a_load_marks_the_library_used(cache):
    digest_file = digest_path(cache["cvodes"])
    os.utime(digest_file, (0, 0))
    sim, _ = paper_run("cvodes")
    assert sim.compiled.cache_hit and time.time() - digest_file.stat().st_mtime < 600


def make_entry(folder, name: str, size: int, age_days: float, now: float):
    library = folder / f"flexlab_{name}.so"
    library.write_bytes(bytes(size))
    digest = folder / f"flexlab_{name}.so.sha256"
    digest.write_text(digest_of(library))
    os.utime(digest, (now - age_days * 86400,) * 2)
    return library


def test_prune_removes_the_unused_then_the_least_recently_used_above_the_size_bound(tmp_path):
    now, mib = time.time(), 2**20
    entries = {name: make_entry(tmp_path, name, mib, age, now)
               for name, age in {"a": 40, "b": 20, "c": 10, "d": 5, "e": 1}.items()}
    (tmp_path / ".build-crashed").mkdir()
    os.utime(tmp_path / ".build-crashed", (now - 2 * 86400,) * 2)
    (tmp_path / ".build-running").mkdir()
    removed = prune(tmp_path, keep=entries["b"], max_mb=3.5, max_age_days=30, now=now)
    assert removed == [entries["a"], entries["c"]]  # a: unused for 40 days; c: the oldest left but the kept b
    assert sorted(p.name for p in tmp_path.glob("flexlab_*.so")) == ["flexlab_b.so", "flexlab_d.so", "flexlab_e.so"]
    assert not list(tmp_path.glob("flexlab_a.*")) and not list(tmp_path.glob("flexlab_c.*"))  # digests too
    assert not (tmp_path / ".build-crashed").exists() and (tmp_path / ".build-running").exists()
    with open(tmp_path / "flexlab_d.lock", "a") as lock:  # d is being rebuilt by another process
        fcntl.flock(lock, fcntl.LOCK_EX)
        assert prune(tmp_path, keep=entries["b"], max_mb=0, max_age_days=30, now=now) == [entries["e"]]


@pytest.mark.slow
def test_a_build_prunes_the_cache_to_its_bound(empty_cache, monkeypatch):
    empty_cache.mkdir()
    stale = make_entry(empty_cache, "stale", 2**20, 1, time.time())
    monkeypatch.setenv(MAX_MB_ENV, "0.5")
    sim, _ = paper_run("cvodes")
    assert not stale.exists() and sim.compiled.library.exists()
    assert list(empty_cache.glob("*.so")) == [sim.compiled.library]


def test_concurrent_builds_of_one_library_compile_it_once(empty_cache):
    barrier, hits = threading.Barrier(2), []

    def build():
        barrier.wait()
        value, _, hit = load_one()
        hits.append((hit, value))

    threads = [threading.Thread(target=build) for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sorted(hits) == [(False, 1), (True, 1)]

