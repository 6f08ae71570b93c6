"""The compile cache: a library is verified before it is loaded, a bad one rebuilt once, the cache pruned,
and a failing compiler reported in one line."""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from flexlab.config import ConfigError
from flexlab.metrics import compute_metrics
from flexlab.sim import build_closed_loop
from flexlab.sim.cache import CACHE_ENV, MAX_MB_ENV, Source, find_compiler, load, prune
from flexlab.sim.integrate import Simulator

from tests.support.cli import run_flexlab
from tests.support.configs import paper_config

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")
PAPER_MAX_ABS_S1_FINAL = 0.10762  # the paper run's final-window max |s1|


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


def paper_run(integrator: str) -> tuple[Simulator, float]:
    cfg = paper_config(f"sim.integrator={integrator}")
    sim = Simulator(build_closed_loop(cfg), cfg.sim)
    return sim, compute_metrics(sim.run(), cfg, sim.loop.layout)["max_abs_s1_final"]


def digest_of(library) -> str:
    return hashlib.sha256(library.read_bytes()).hexdigest()


@pytest.mark.slow
@pytest.mark.parametrize("integrator", ["bdf", "cvodes"])
@pytest.mark.parametrize("corruption", sorted(CORRUPTIONS))
def test_a_corrupted_library_is_rebuilt_before_it_is_loaded(cache, integrator, corruption):
    library = cache[integrator]
    library.write_bytes(CORRUPTIONS[corruption](library.read_bytes()))
    with pytest.warns(UserWarning, match="does not match its sha256 digest.*rebuilding it"):
        sim, tracking = paper_run(integrator)
    assert sim.backend == "compiled" and not sim.compiled.cache_hit
    assert tracking == pytest.approx(PAPER_MAX_ABS_S1_FINAL, abs=5e-6)
    assert (library.parent / f"{library.name}.sha256").read_text().strip() == digest_of(library)


def test_a_truncated_library_would_kill_the_process_that_loads_it(cache, tmp_path):
    """Why the digest is checked first: mapping a truncated library is a SIGBUS, not an exception."""
    truncated = tmp_path / "truncated.so"
    truncated.write_bytes(CORRUPTIONS["truncated"](cache["bdf"].read_bytes()))
    proc = subprocess.run([sys.executable, "-c", f"import ctypes; ctypes.CDLL({str(truncated)!r})"],
                          capture_output=True)
    assert proc.returncode == -signal.SIGBUS


@pytest.mark.slow
def test_a_library_without_its_digest_is_rebuilt(cache):
    (cache["bdf"].parent / f"{cache['bdf'].name}.sha256").unlink()
    with pytest.warns(UserWarning, match="has no digest beside it; rebuilding it"):
        sim, tracking = paper_run("bdf")
    assert not sim.compiled.cache_hit and tracking == pytest.approx(PAPER_MAX_ABS_S1_FINAL, abs=5e-6)


@pytest.mark.slow
def test_a_verified_library_that_fails_to_load_is_rebuilt(cache):
    library = cache["cvodes"]
    library.write_bytes(b"not a shared library")
    (library.parent / f"{library.name}.sha256").write_text(digest_of(library))  # the digest matches: loading fails
    with pytest.warns(UserWarning, match="could not be loaded.*rebuilding it"):
        sim, tracking = paper_run("cvodes")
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
def test_a_library_that_does_not_load_even_rebuilt_is_one_clear_error(empty_cache, tmp_path, monkeypatch):
    monkeypatch.setenv("CC", fake_compiler(tmp_path, GARBAGE_LINKER))
    with pytest.raises(ConfigError) as first:  # built now: fails at once, nothing to rebuild
        paper_run("bdf")
    with pytest.warns(UserWarning, match="could not be loaded.*rebuilding it"), pytest.raises(ConfigError) as again:
        paper_run("bdf")  # the cached one: rebuilt once, then the error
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


def test_a_cache_that_cannot_be_written_is_one_line(tmp_path, monkeypatch):
    (tmp_path / "not_a_folder").write_text("")
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "not_a_folder"))
    with pytest.raises(ConfigError, match=r"building it failed: the compile cache .*not_a_folder cannot be written"):
        paper_run("bdf")
    with pytest.warns(UserWarning, match="using CasADi's evaluator: the compile cache"):
        sim, tracking = paper_run("cvodes")
    assert sim.backend == "casadi" and tracking == pytest.approx(PAPER_MAX_ABS_S1_FINAL, abs=5e-6)


@pytest.mark.slow
def test_the_command_line_prints_a_failing_compiler_in_one_line(empty_cache, tmp_path, monkeypatch):
    monkeypatch.setenv("CC", fake_compiler(tmp_path, "echo 'cc1: error: garbage option' >&2; exit 4\n"))
    proc = run_flexlab("+experiment=paper", "sim.integrator=bdf", "run.publish_dir=null", run_dir=tmp_path / "run")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "flexlab: invalid configuration: sim.integrator = 'bdf' is invalid: the bdf integrator runs only as "
        "compiled C, and building it failed: cc failed on flexlab_model.c (exit 4): cc1: error: garbage option"]


def test_a_load_marks_the_library_used(cache):
    digest_file = cache["cvodes"].parent / f"{cache['cvodes'].name}.sha256"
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
    compiler = find_compiler()
    sources = [Source("one.c", "int flexlab_one(void) { return 1; }\n")]
    barrier, hits = threading.Barrier(2), []

    def build():
        barrier.wait()
        handle, _, hit = load(sources, compiler, lambda path: __import__("ctypes").CDLL(str(path)))
        hits.append((hit, handle.flexlab_one()))

    threads = [threading.Thread(target=build) for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sorted(hits) == [(False, 1), (True, 1)]
