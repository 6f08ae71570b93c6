"""The compiled closed loop: same answer as CasADi's evaluator, cached on disk, with a fallback."""

from __future__ import annotations

import hashlib
import logging

import numpy as np
import pytest

from flexlab.config import ConfigError, compose, to_typed
from flexlab.metrics import compute_metrics
from flexlab.sim import build_closed_loop
from flexlab.sim.compile import compile_functions, find_compiler
from flexlab.sim.integrate import Simulator


def config(*overrides: str):
    return to_typed(compose(["+experiment=paper", *overrides]))


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh, private compile cache for one test."""
    monkeypatch.setenv("FLEXLAB_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


needs_compiler = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")


@pytest.mark.slow
@needs_compiler
def test_compiled_and_uncompiled_give_the_same_run(cache):
    cfg = config()
    loop = build_closed_loop(cfg)
    compiled = Simulator(loop, cfg.sim)
    evaluated = Simulator(loop, config("sim.compile=never").sim)
    assert compiled.backend == "compiled" and evaluated.backend == "casadi"
    a, b = compiled.run(), evaluated.run()
    assert a.status.value == b.status.value == "ok"
    np.testing.assert_allclose(a.states, b.states, rtol=0, atol=1e-10)
    for name in a.signals:
        np.testing.assert_allclose(a.signals[name], b.signals[name], rtol=0, atol=1e-9, err_msg=name)
    ma, mb = compute_metrics(a, cfg, loop.layout), compute_metrics(b, cfg, loop.layout)
    assert ma["max_abs_s1_final"] == pytest.approx(mb["max_abs_s1_final"], rel=1e-10)


def test_no_compiler_falls_back_to_casadi_with_the_same_answer(cache, monkeypatch):
    cfg = config()
    loop = build_closed_loop(cfg)
    reference = Simulator(loop, config("sim.compile=never").sim).run()
    monkeypatch.setenv("CC", "")  # no compiler at all
    assert find_compiler() is None
    sim = Simulator(loop, cfg.sim)
    assert sim.backend == "casadi" and "no C compiler" in sim.compiled.reason
    assert not cache.exists() or not list(cache.glob("*.so"))
    np.testing.assert_array_equal(sim.run().states, reference.states)


def test_a_failing_compiler_says_so_in_one_line_and_falls_back(cache, monkeypatch, caplog):
    monkeypatch.setenv("CC", "false")  # exists, exits 1
    cfg = config()
    caplog.set_level(logging.WARNING, logger="flexlab.sim.compile")
    sim = Simulator(build_closed_loop(cfg), cfg.sim)
    assert [r.getMessage() for r in caplog.records] == [
        "flexlab: compiling the model failed, using CasADi's evaluator: false failed on flexlab_model.c (exit 1): "
        "no output"]
    assert sim.backend == "casadi" and sim.run().status.value == "ok"


@pytest.mark.slow
@needs_compiler
def test_second_build_loads_the_cached_library_and_another_structure_compiles_anew(cache):
    cfg = config()
    loop = build_closed_loop(cfg)
    first = Simulator(loop, cfg.sim).compiled
    assert not first.cache_hit and first.library.exists()
    stamp = first.library.stat().st_mtime_ns
    second = Simulator(build_closed_loop(config()), cfg.sim).compiled
    assert second.cache_hit and second.library == first.library
    assert first.library.stat().st_mtime_ns == stamp  # not rebuilt
    # Numbers are runtime parameters: other gains, plant and reference values share the library ...
    for override in ("controller.c1=5.0", "controller.tau3=1.5", "plant.K=36", "reference.omega=2"):
        again = Simulator(build_closed_loop(config(override)), cfg.sim).compiled
        assert again.cache_hit and again.library == first.library, override
    # ... a change of structure (5 RBF centres instead of 7: fewer states) builds its own.
    other = Simulator(build_closed_loop(config("controller.rbf.centres=null", "controller.rbf.nodes=5",
                                               "controller.W0=null", "controller.theta0=null")), cfg.sim).compiled
    assert not other.cache_hit and other.library != first.library
    assert sorted(p.name for p in cache.glob("*.so")) == sorted([first.library.name, other.library.name])
    for library in (first.library, other.library):  # each beside its digest
        digest = hashlib.sha256(library.read_bytes()).hexdigest()
        assert (cache / f"{library.name}.sha256").read_text().strip() == digest


def test_invalid_compile_mode_is_rejected_by_key():
    with pytest.raises(ConfigError) as err:
        config("sim.compile=sometimes")
    assert err.value.key == "sim.compile" and "auto" in str(err.value)
    with pytest.raises(ValueError, match="sim.compile"):
        compile_functions([], mode="sometimes")


def test_invalid_linear_solver_is_rejected_by_key():
    with pytest.raises(ConfigError) as err:
        config("sim.linear_solver=ma27")
    assert err.value.key == "sim.linear_solver" and "lapacklu" in str(err.value)
