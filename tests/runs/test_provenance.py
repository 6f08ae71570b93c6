"""Provenance tells the truth: untracked code and loaded plugins are recorded and make a result dirty, and
no record names a path of the machine it was made on (a committed report must not)."""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from flexlab import registry
from flexlab.runs import provenance, publish, runfiles
from tests.support import ROOT
from tests.support.clone import git, porcelain, snapshot_clone

SHORT = ["+experiment=paper", "sim.T=2", "metrics.final_window_s=1", "run.figures=false"]
# A plugin that patches a metric: the case that published a wrong number as "no uncommitted changes".
PATCH = '''"""Reports a better tracking error than the loop had."""
import flexlab.jobs.run.simulate as simulate

_measured = simulate.compute_metrics


def _patched(*args, **kwargs):
    return {**_measured(*args, **kwargs), "max_abs_s1_final": 0.0}


simulate.compute_metrics = _patched
'''


def machine_paths(record) -> list[str]:
    """Every string in a JSON record that is an absolute path or names a folder under experiments/runs/."""
    found = []
    if isinstance(record, dict):
        for value in record.values():
            found += machine_paths(value)
    elif isinstance(record, list):
        for value in record:
            found += machine_paths(value)
    elif isinstance(record, str):
        text = record.partition("=")[2] if re.match(r"^[+~]*[\w.]+=", record) else record  # an override's value
        if text.startswith(("/", "~")) or "experiments/runs/" in record or re.match(r"^[A-Za-z]:\\", text):
            found.append(record)
    return found


@pytest.fixture
def no_plugins(monkeypatch):
    monkeypatch.setattr(registry, "_plugins", {})


def test_a_loaded_plugin_is_recorded_with_its_file_digest_and_counts_as_uncommitted(tmp_path, monkeypatch,
                                                                                  no_plugins):
    (tmp_path / "flexlab_test_plugin_a.py").write_text("VALUE = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv(registry.PLUGINS_ENV, "flexlab_test_plugin_a")
    assert registry.load_plugins() == ["flexlab_test_plugin_a"]
    digest = hashlib.sha256((tmp_path / "flexlab_test_plugin_a.py").read_bytes()).hexdigest()
    assert provenance.plugins() == [{"module": "flexlab_test_plugin_a", "named_in": registry.PLUGINS_ENV,
                                     "file": "flexlab_test_plugin_a.py", "sha256": digest,
                                     "in_checkout": False, "committed": False}]
    state = provenance.git_state()
    if state["commit"] is not None:  # in a checkout: the plugin alone makes it dirty
        assert state["dirty"] is True
        assert "plugin flexlab_test_plugin_a (flexlab_test_plugin_a.py)" in provenance.uncommitted_code()


def test_a_committed_plugin_of_the_checkout_is_committed_code(monkeypatch, no_plugins):
    example = ROOT / "docs" / "examples" / "my_controller"
    if provenance.git_state()["commit"] is None or provenance.changed_files() or \
            "docs/examples/my_controller/my_pid.py" not in git("ls-files", cwd=ROOT):
        pytest.skip("needs a checkout where the example plugin is committed and unchanged")
    monkeypatch.syspath_prepend(str(example))
    monkeypatch.setenv(registry.PLUGINS_ENV, "my_pid")
    registry.load_plugins()
    (record,) = provenance.plugins()
    assert record["file"] == "docs/examples/my_controller/my_pid.py" and record["committed"] is True


def test_a_plugin_that_cannot_be_imported_is_one_line_naming_it(monkeypatch, no_plugins):
    monkeypatch.setenv(registry.PLUGINS_ENV, "flexlab_no_such_module")
    with pytest.raises(registry.PluginError) as err:
        registry.load_plugins()
    assert str(err.value) == ("FLEXLAB_PLUGINS names the module 'flexlab_no_such_module', which cannot be "
                              "imported: ModuleNotFoundError: No module named 'flexlab_no_such_module'")


def test_a_plugin_whose_code_raises_is_one_line_naming_it(tmp_path, monkeypatch, no_plugins):
    (tmp_path / "flexlab_test_plugin_b.py").write_text("raise RuntimeError('broken\\nsecond line')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv(registry.PLUGINS_ENV, "flexlab_test_plugin_b")
    with pytest.raises(registry.PluginError, match=r"'flexlab_test_plugin_b', which cannot be imported: "
                                                   r"RuntimeError: broken$"):
        registry.load_plugins()


def test_the_program_is_named_relative_to_the_checkout():
    main = provenance.SOURCE_ROOT / "flexlab" / "__main__.py"
    assert provenance.portable_argv([str(main), "+experiment=paper"]) == ["flexlab/__main__.py", "+experiment=paper"]
    assert provenance.portable_argv(["/opt/elsewhere/bin/flexlab", "x=1"]) == ["flexlab", "x=1"]
    assert provenance.portable_argv(["-c"]) == ["-c"]
    assert provenance.portable_argv([str(main), "hydra.run.dir=/tmp/x", "+hydra.sweep.dir=s", "a.dir=/y"]) == [
        "flexlab/__main__.py", "hydra.run.dir=<run folder>", "+hydra.sweep.dir=<sweep folder>", "a.dir=/y"]
    assert publish.published_from(Path("/somewhere/experiments/runs/2026_paper_1-ab")) == "2026_paper_1-ab"


def test_machine_paths_finds_what_it_must():
    assert machine_paths({"a": ["/work/x", "hydra.run.dir=/tmp/y", "ok", "experiments/runs/z"], "b": 1}) == [
        "/work/x", "hydra.run.dir=/tmp/y", "experiments/runs/z"]
    assert machine_paths({"argv": ["flexlab/__main__.py", "+experiment=paper"], "from": "2026_paper"}) == []


def test_no_committed_report_names_a_path_of_the_machine_it_was_made_on():
    records = sorted((ROOT / "reports").rglob(runfiles.PROVENANCE))
    assert records
    found = {str(p.relative_to(ROOT)): machine_paths(runfiles.read_json(p)) for p in records}
    assert {name: paths for name, paths in found.items() if paths} == {}


def _flexlab(clone: Path, *args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=clone, capture_output=True, text=True, timeout=300,
                          env={**os.environ, **(env or {})})


@pytest.fixture(scope="module")
def clone(tmp_path_factory):
    return snapshot_clone(tmp_path_factory.mktemp("provenance") / "flexlab")


@pytest.fixture
def head(clone):
    yield git("rev-parse", "HEAD", cwd=clone).strip()
    git("clean", "-fdq", "--", "flexlab", "reports", cwd=clone)


@pytest.mark.slow
def test_a_fresh_run_and_publish_name_no_path_of_the_machine(clone, head, tmp_path):
    out = _flexlab(clone, "-m", "flexlab", *SHORT)  # the default folder, under experiments/runs/
    assert out.returncode == 0, out.stderr
    folder = Path(out.stdout.strip().splitlines()[-1].split(" -> ")[1])
    assert (clone / "experiments" / "runs") in folder.parents
    assert machine_paths(runfiles.read_json(folder / runfiles.PROVENANCE)) == []
    published = _flexlab(clone, "-m", "flexlab.publish", str(folder), "--to", str(tmp_path / "pub"))
    assert published.returncode == 0, published.stderr
    record = runfiles.read_json(tmp_path / "pub" / runfiles.PROVENANCE)
    assert record["published_from"] == folder.name and record["git"] == {"commits": [head], "dirty": False}
    assert record["source_provenance"]["argv"] == ["flexlab/__main__.py", *SHORT]
    assert machine_paths(record) == []
    assert porcelain(clone) == ""


@pytest.mark.slow
def test_an_untracked_plugin_patching_a_metric_is_recorded_and_refused_for_publishing(clone, head, tmp_path):
    plugins = tmp_path / "plugins"
    plugins.mkdir()
    (plugins / "patch_metrics.py").write_text(PATCH)
    env = {"FLEXLAB_PLUGINS": "patch_metrics",
           "PYTHONPATH": os.pathsep.join(filter(None, [str(plugins), os.environ.get("PYTHONPATH")]))}
    refused = _flexlab(clone, "-m", "flexlab", *SHORT, "run.publish=true", f"run.publish_dir={tmp_path / 'pub'}",
                       f"hydra.run.dir={tmp_path / 'refused'}", env=env)
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1, refused.stderr
    assert "plugin patch_metrics (patch_metrics.py)" in refused.stderr
    folder = tmp_path / "run"
    made = _flexlab(clone, "-m", "flexlab", *SHORT, f"hydra.run.dir={folder}", env=env)
    assert made.returncode == 0, made.stderr
    assert runfiles.read_json(folder / runfiles.METRICS)["max_abs_s1_final"] == 0.0  # the plugin did patch it
    record = runfiles.read_json(folder / runfiles.PROVENANCE)
    assert record["git"]["dirty"] is True and record["git"]["changed"] == [] == record["git"]["untracked"]
    assert record["plugins"] == [{"module": "patch_metrics", "named_in": "FLEXLAB_PLUGINS", "file": "patch_metrics.py",
                                  "sha256": hashlib.sha256(PATCH.encode()).hexdigest(), "in_checkout": False,
                                  "committed": False}]
    out = _flexlab(clone, "-m", "flexlab.publish", str(folder), "--to", str(tmp_path / "pub"))
    assert out.returncode == 2 and "was made from uncommitted code" in out.stderr
    assert not (tmp_path / "pub").exists()


@pytest.mark.slow
def test_an_untracked_file_in_the_package_makes_the_run_dirty(clone, head, tmp_path):
    (clone / "flexlab" / "scratch_untracked.py").write_text("x = 1\n")
    folder = tmp_path / "run"
    made = _flexlab(clone, "-m", "flexlab", *SHORT, f"hydra.run.dir={folder}")
    assert made.returncode == 0, made.stderr
    git_record = runfiles.read_json(folder / runfiles.PROVENANCE)["git"]
    assert git_record == {"commit": head, "dirty": True, "changed": [], "untracked": ["flexlab/scratch_untracked.py"]}
    out = _flexlab(clone, "-m", "flexlab.publish", str(folder), "--to", str(tmp_path / "pub"))
    assert out.returncode == 2 and "was made from uncommitted code" in out.stderr


@pytest.mark.slow
def test_a_missing_plugin_module_is_one_line_and_writes_nothing(clone, head, tmp_path):
    env = {"FLEXLAB_PLUGINS": "nonexistent_mod"}
    folder = tmp_path / "run"
    out = _flexlab(clone, "-m", "flexlab", *SHORT, f"hydra.run.dir={folder}", env=env)
    line = ("FLEXLAB_PLUGINS names the module 'nonexistent_mod', which cannot be imported: "
            "ModuleNotFoundError: No module named 'nonexistent_mod'\n")
    assert (out.returncode, out.stderr) == (2, f"flexlab: {line}") and not folder.exists()
    made = _flexlab(clone, "-m", "flexlab", *SHORT, f"hydra.run.dir={folder}")
    assert made.returncode == 0, made.stderr
    before = {p: p.stat().st_mtime_ns for p in folder.rglob("*")}
    out = _flexlab(clone, "-m", "flexlab.rerender", str(folder), env=env)
    assert (out.returncode, out.stderr) == (2, f"flexlab.rerender: {line}")
    assert {p: p.stat().st_mtime_ns for p in folder.rglob("*")} == before
