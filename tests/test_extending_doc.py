"""docs/extending.md tells the truth: the files it shows are the example's files, and its commands run.

Each code block of the guide that shows a file is preceded by ``<!-- file: PATH -->`` and must be
that file, byte for byte, and every file of ``docs/examples/my_controller/`` must be shown.  The
Python block (``<!-- python: api -->``) runs as written; each command block
(``<!-- command: NAME -->``) is run as written too, from a temporary folder (its
``docs/examples/...`` paths made absolute, a short horizon appended), and its run folder must say
what the guide says: the estimator the controller declares decides whether P1, P2a-c and P5 are
judged or ``not applicable``, its integral state is bounded in the group it declares, and the
comparison experiment of the user's folder runs with the user's controller as its first variant.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from flexlab import config
from flexlab.config.errors import one_line
from tests.support import ROOT

DOC = ROOT / "docs" / "extending.md"
EXAMPLE = ROOT / "docs" / "examples" / "my_controller"
SHORT = ["sim.T=2", "metrics.final_window_s=1", "run.figures=false"]
BLOCK = re.compile(r"<!-- (file|command|python): (\S+) -->\n```[a-z]*\n(.*?)```\n", re.S)
ESTIMATOR_CLAIMS = ("P1", "P2a", "P2b", "P2c", "P5")


def shown(kind: str) -> dict[str, str]:
    """The guide's blocks of one kind (``file``, ``command`` or ``python``), by the name in their marker."""
    blocks = [(name, text) for k, name, text in BLOCK.findall(DOC.read_text()) if k == kind]
    assert len({name for name, _ in blocks}) == len(blocks), f"two {kind} blocks with the same name"
    return dict(blocks)


def run_documented(name: str, folder: Path) -> tuple[subprocess.CompletedProcess, Path]:
    """The guide's command ``name``, run from ``folder`` with a short horizon; (the process, its run folder)."""
    text = shown("command")[name].strip()
    words = shlex.split(text.replace("docs/examples/", f"{ROOT}/docs/examples/"))
    env_words = [w for w in words if re.fullmatch(r"[A-Z_]+=.*", w)]
    assert words[:len(env_words)] == env_words and words[len(env_words):len(env_words) + 3] == [
        "python", "-m", "flexlab"], text
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")  # no __pycache__ in docs/examples
    env.pop("FLEXLAB_PLUGINS", None)
    env.update(w.split("=", 1) for w in env_words)
    run_dir = folder / "run"
    done = subprocess.run([sys.executable, *words[len(env_words) + 1:], *SHORT, f"hydra.run.dir={run_dir}"],
                          cwd=folder, env=env, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr[-3000:]
    return done, run_dir


def claims_of(folder: Path) -> dict[str, dict]:
    return {c["id"]: c for c in json.loads((folder / "claims.json").read_text())}


def test_the_files_the_guide_shows_are_the_example_files():
    files = shown("file")
    example = sorted(p.relative_to(ROOT).as_posix() for p in EXAMPLE.rglob("*")
                     if p.is_file() and "__pycache__" not in p.parts)
    assert sorted(files) == example
    for name, text in files.items():
        assert text == (ROOT / name).read_text(), f"docs/extending.md shows another {name}"


@pytest.mark.slow
def test_the_documented_run_judges_the_observer_claims(tmp_path):
    done, run = run_documented("run", tmp_path)
    assert "flexlab: paper: status=ok" in done.stdout
    assert json.loads((run / "metrics.json").read_text())["status"] == "ok"
    claims = claims_of(run)
    assert list(claims) == ["P1", "P2a", "P2b", "P2c", "P3", "P4", "P5"]
    for claim in claims.values():  # the Luenberger observer is in the loop: every claim is judged
        assert claim["verdict"] in ("holds", "fails", "inconclusive"), (claim["id"], claim["detail"])
    assert "observer.L" in claims["P1"]["detail"]
    groups = claims["P3"]["evidence"]["groups"]
    assert groups["filters"] == ["xi"] and groups["estimates"] == ["xhat1", "xhat2", "xhat3", "xhat4"]
    assert sorted(claims["P5"]["evidence"]["max_abs_final"]) == ["e1", "e2", "e3", "e4"]
    frame = pd.read_parquet(run / "timeseries.parquet")
    assert {"xi", "theta_d", "xhat3", "xhat4"} <= set(frame.columns)
    report = (run / "report.md").read_text()
    assert "Controller: my PID, kp = 100.0, kd = 20.0, ki = 10.0, feedback = observer" in report
    # The plugin's module is recorded: the command line alone does not say which code ran.
    implementation = json.loads((run / "provenance.json").read_text())["implementation"]
    assert implementation == {"plant": "flexlab.model.flexible_joint", "controller": "my_pid"}


@pytest.mark.slow
def test_the_documented_state_feedback_run_has_no_estimator_claims(tmp_path):
    done, run = run_documented("state", tmp_path)
    assert json.loads((run / "metrics.json").read_text())["status"] == "ok"
    claims = claims_of(run)
    for key in ESTIMATOR_CLAIMS:
        assert claims[key]["verdict"] == "not applicable", key
        assert "controller 'my_pid'" in claims[key]["detail"] or "no estimator" in claims[key]["detail"], key
    assert claims["P3"]["verdict"] != "not applicable" and claims["P4"]["verdict"] != "not applicable"
    groups = claims["P3"]["evidence"]["groups"]
    assert groups["filters"] == ["xi"] and "estimates" not in groups
    assert "P1=not applicable" in done.stdout


@pytest.mark.slow
def test_the_documented_comparison_runs_the_users_experiment_and_option(tmp_path):
    """The experiment and the variants' option come from the user's folder: the variants must be
    composed with the command line's hydra.searchpath (they were not, and this stopped with
    '+experiment=my_pid_vs_baselines: no such experiment')."""
    done, job = run_documented("comparison", tmp_path)
    summary = json.loads((job / "comparison.json").read_text())
    assert summary["claimed"] == "my_pid" and list(summary["metrics"]) == ["my_pid", "backstepping_observer", "eso"]
    assert [s["step"] for s in summary["law_sizes"]["my_pid"]] == ["theta_d", "u"]
    verdicts = {c["id"]: c["verdict"] for c in summary["claims"]}
    assert verdicts["P6"] == "inconclusive" and {"P7a", "P7b", "P8"} <= set(verdicts)
    variant = job / "variants" / "my_pid"
    assert json.loads((variant / "metrics.json").read_text())["status"] == "ok"
    assert claims_of(variant)["P5"]["verdict"] != "not applicable"
    assert "flexlab: my_pid: status=ok" in done.stdout


def test_the_documented_python_snippet_runs(monkeypatch):
    monkeypatch.chdir(ROOT)  # the snippet's search path is relative to the repository's top folder
    monkeypatch.syspath_prepend(str(EXAMPLE))
    monkeypatch.setattr(sys, "dont_write_bytecode", True)
    namespace: dict = {}
    exec(shown("python")["api"], namespace)  # noqa: S102 - the guide's own code
    outcome = namespace["outcome"]
    assert outcome.metrics["status"] == "ok" and outcome.loop.layout.controller == "my_pid"
    assert outcome.loop.layout.estimator == "luenberger" and "xi" in outcome.frame.columns


def test_an_option_whose_schema_nobody_registered_names_the_plugin_variable(tmp_path):
    """Forgetting FLEXLAB_PLUGINS used to say 'controller=ghost_schema: no such option ...; the choices are: (none)'."""
    (tmp_path / "controller").mkdir()
    (tmp_path / "controller" / "ghost.yaml").write_text("defaults:\n  - ghost_schema\n  - _self_\nname: ghost\n")
    with pytest.raises(Exception) as caught:
        config.compose([f"hydra.searchpath=[file://{tmp_path}]", "controller=ghost"])
    line = one_line(caught.value)
    assert line is not None and line.startswith("controller=ghost_schema: no schema 'ghost_schema' is registered")
    assert "nn_dsc_schema" in line and "FLEXLAB_PLUGINS" in line and "'ghost'" in line
