"""flexlab's own C (flexlab/sim/c): compiles without a warning, its header is the one statement of the
return codes and the driver signature, it ships in the package, it builds for a debugger, and it is built
for this machine's instructions without a number changing."""

from __future__ import annotations

import ctypes
import fnmatch
import subprocess
import tomllib

import numpy as np
import pytest

from flexlab.sim import build_closed_loop
from flexlab.sim import cache
from flexlab.sim.cache import CACHE_ENV, DEBUG_ENV, NATIVE_TARGET, Source, find_compiler, flags, library_key
from flexlab.sim.integrate import INTEGRATORS, Simulator
from flexlab.sim.native import C_DIR, CODES, SIGNATURE, NativeIntegrator, model_functions, read_header

from tests.support.configs import paper_config
from tests.support import ROOT

DRIVERS = sorted(name for name, cls in INTEGRATORS.items() if issubclass(cls, NativeIntegrator))


def simulator(integrator: str, *overrides: str) -> Simulator:
    cfg = paper_config(f"sim.integrator={integrator}", *overrides)
    return Simulator(build_closed_loop(cfg), cfg.sim)


@pytest.fixture(scope="module")
def loop():
    return build_closed_loop(paper_config())


@pytest.mark.slow
@pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")
@pytest.mark.parametrize("name", DRIVERS)
def test_every_driver_compiles_without_a_warning(name, loop, tmp_path):
    """Each of our files of a driver's library, with the paper loop's definitions, as the build compiles it."""
    integrator = INTEGRATORS[name]()
    sources = integrator.sources(model_functions(loop, integrator.JACOBIAN))
    for source in sources:
        (tmp_path / source.name).write_text(source.text)
    ours = [s.name for s in sources if s.ours and s.name.endswith(".c")]
    assert ours == ["common.c", integrator.C_FILE]
    assert {"-Wall", "-Wextra", "-O3", "-ffp-contract=off"} <= set(flags(True, find_compiler()))
    assert not any("fast-math" in flag for flag in flags(True, find_compiler()) + flags(False, find_compiler()))
    for file in ours:
        source = next(s for s in sources if s.name == file)
        assert any(name == "NATIVE_NX" for name, _ in source.defines)
        proc = subprocess.run(source.command(find_compiler()), cwd=tmp_path, capture_output=True, text=True)
        assert proc.returncode == 0 and proc.stdout + proc.stderr == "", f"{file}:\n{proc.stderr}"


def test_no_c_is_written_by_python():
    """The C is .c/.h files; Python passes the loop's numbers as compiler definitions, never as C text."""
    for module in (ROOT / "flexlab").rglob("*.py"):
        text = module.read_text()
        for c in ("#define", "#include", "for (int", "static const", "static void", "double *"):
            assert c not in text, (module.relative_to(ROOT).as_posix(), c)


def test_the_header_states_the_codes_and_the_signature():
    codes, signature = read_header((C_DIR / "native.h").read_text())
    assert (codes, signature) == (CODES, SIGNATURE)
    assert set(codes) == {"OK", "DIVERGED", "MAX_STEPS", "UNDERFLOW", "NONFINITE", "STEP_FAILED"}
    assert len(set(codes.values())) == len(codes)
    assert [name for name, _ in signature] == ["x0", "p", "grid", "n_grid", "rtol", "atol", "bound", "max_steps",
                                               "out", "signals", "n_out", "t_end", "stats"]


def test_python_follows_a_changed_header():
    """Renumbered codes and reordered parameters are read as written; an unknown type is refused."""
    header = """/* a comment { = 7 } */
    enum flexlab_status { FLEXLAB_OK = 3, /* ok */ FLEXLAB_DIVERGED = 0 };
    typedef int flexlab_driver(double *out, long long n_grid,
                               const double *x0, double rtol);"""
    codes, signature = read_header(header)
    assert codes == {"OK": 3, "DIVERGED": 0}
    assert signature == [("out", ctypes.c_void_p), ("n_grid", ctypes.c_longlong), ("x0", ctypes.c_void_p),
                         ("rtol", ctypes.c_double)]
    with pytest.raises(ValueError, match="float rtol"):
        read_header(header.replace("double rtol", "float rtol"))


def test_the_c_files_ship_with_the_package():
    """Every file of flexlab/sim/c is matched by pyproject's package data (a non-editable install compiles them)."""
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["flexlab"]
    files = sorted(p.relative_to(ROOT / "flexlab").as_posix() for p in C_DIR.iterdir())
    assert files and all(any(fnmatch.fnmatch(f, pattern) for pattern in patterns) for f in files)


@pytest.mark.slow
@pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")
def test_debug_build_keeps_its_sources_and_says_where(tmp_path, monkeypatch, capfd):
    """FLEXLAB_DEBUG_BUILD=1: -g -O0, the sources beside the library, its paths on stderr; the same numbers."""
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    release = simulator("dopri5")
    monkeypatch.setenv(DEBUG_ENV, "1")
    debug = simulator("dopri5")
    library = debug.compiled.library
    sources = library.with_suffix(".src")
    assert library != release.compiled.library  # its own cache entry
    kept = {p.name for p in sources.iterdir()}
    assert {"dopri5.c", "common.c", "native.h", "flexlab_model.c", "library_key.c", "commands.txt"} <= kept
    commands = (sources / "commands.txt").read_text().splitlines()
    assert len(commands) == 4 and all(" -g " in c for c in commands)  # the library's identity (cache.py) too
    assert sum("-DNATIVE_NX=" in c for c in commands) == 2  # our two files, not CasADi's
    assert b".debug_info" in library.read_bytes()
    assert f"{library}, sources in {sources}" in capfd.readouterr().err
    np.testing.assert_array_equal(debug.run().states, release.run().states)  # -O0: the same numbers


def test_optimised_builds_target_this_machine_and_the_key_names_it(monkeypatch):
    """-march=native joins an optimised build when the compiler accepts it (not a debug build), and what
    it expands to on this machine is part of the library's key: another machine gets its own library."""
    source, compiler = Source("one.c", "int one(void) { return 1; }\n"), "cc"
    monkeypatch.setattr(cache, "_native_target", lambda _: "-march=znver3 -mavx2")
    assert NATIVE_TARGET in flags(True, compiler) and NATIVE_TARGET in flags(False, compiler)
    znver3 = library_key([source], compiler)
    monkeypatch.setattr(cache, "_native_target", lambda _: "-march=skylake -mavx2")
    assert library_key([source], compiler) != znver3
    monkeypatch.setattr(cache, "_native_target", lambda _: "")  # a compiler that refuses the flag
    assert NATIVE_TARGET not in flags(True, compiler)
    monkeypatch.setattr(cache, "_native_target", lambda _: "-march=znver3 -mavx2")
    monkeypatch.setenv(DEBUG_ENV, "1")
    assert NATIVE_TARGET not in flags(True, compiler)


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")
def test_the_native_target_is_what_the_compiler_makes_of_it_or_nothing_if_it_refuses(tmp_path):
    """The real compiler names a processor for -march=native (its expansion, not the flag's text); a
    compiler that rejects the flag gives "" (and so builds without it)."""
    expansion = cache._native_target(find_compiler())
    assert "-march=" in expansion.replace(NATIVE_TARGET, "")
    refusing = tmp_path / "refusing-cc"
    refusing.write_text(f'#!/bin/sh\nfor a; do [ "$a" = "{NATIVE_TARGET}" ] && exit 1; done\n'
                        f'exec {find_compiler()} "$@"\n')
    refusing.chmod(0o755)
    assert cache._native_target(str(refusing)) == ""
    assert NATIVE_TARGET not in flags(True, str(refusing))


@pytest.mark.slow
@pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")
@pytest.mark.parametrize("integrator", ["bdf", "dopri5"])
def test_the_native_target_changes_no_number(integrator, tmp_path, monkeypatch):
    """The libraries built with and without -march=native give bit-identical trajectories (contraction is
    off and nothing is reassociated, so vector instructions compute the same operations in the same order)."""
    if not cache._native_target(find_compiler()):
        pytest.skip("this compiler does not accept -march=native")
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "native"))
    native = simulator(integrator, "sim.T=5", "metrics.final_window_s=1")
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "generic"))
    monkeypatch.setattr(cache, "_native_target", lambda _: "")
    generic = simulator(integrator, "sim.T=5", "metrics.final_window_s=1")
    assert native.compiled.library.name != generic.compiled.library.name
    np.testing.assert_array_equal(native.run().states, generic.run().states)
