"""flexlab's own C (flexlab/sim/c): compiles without a warning, its header is the one statement of the
return codes and the driver signature, it ships in the package, and it builds for a debugger."""

from __future__ import annotations

import ctypes
import fnmatch
import subprocess
import tomllib

import numpy as np
import pytest

from flexlab.sim import build_closed_loop
from flexlab.sim.cache import CACHE_ENV, DEBUG_ENV, find_compiler, flags
from flexlab.sim.integrate import INTEGRATORS, Simulator
from flexlab.sim.native import C_DIR, CODES, SIGNATURE, NativeIntegrator, model_functions, read_header

from tests.support.configs import paper_config
from tests.support import ROOT

DRIVERS = sorted(name for name, cls in INTEGRATORS.items() if issubclass(cls, NativeIntegrator))


def simulator(integrator: str) -> Simulator:
    cfg = paper_config(f"sim.integrator={integrator}")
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
    assert {"-Wall", "-Wextra", "-O3", "-ffp-contract=off"} <= set(flags(True))
    assert not any("fast-math" in flag for flag in flags(True) + flags(False))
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
