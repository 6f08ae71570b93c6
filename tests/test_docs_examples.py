"""Every example of docs/*.md runs: each ``python -m flexlab...`` line of their bash blocks (made small by its
own overrides, as tests/test_clean_clone.py makes the README's) and the Python blocks no other test runs.

Where the examples are run elsewhere, as written: docs/api.md's Python blocks (tests/test_api.py),
docs/extending.md's commands and Python (tests/test_extending_doc.py, which also checks what their run
folders say).  A new command in a doc is run here, or this test says it is not.
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys

import numpy as np
import pytest

from tests.support import ROOT
from tests.test_clean_clone import shortened

ELSEWHERE = {"extending.md": "tests/test_extending_doc.py runs its commands and checks their run folders"}


def doc_commands() -> list[tuple[str, str]]:
    """(doc, command) for every ``python -m flexlab...`` line of every ```bash block of docs/*.md."""
    found = []
    for doc in sorted((ROOT / "docs").glob("*.md")):
        for block in re.findall(r"```bash\n(.*?)```", doc.read_text(), re.S):
            for line in re.sub(r"\\\n\s*", " ", block).splitlines():  # a command continued with \ is one line
                command = line.split("#", 1)[0].strip()
                if "python -m flexlab" in command:
                    found.append((doc.name, command))
    return found


def test_every_doc_command_is_run_somewhere():
    commands = doc_commands()
    docs = {doc for doc, _ in commands}
    assert {"api.md", "configs.md", "extending.md"} <= docs
    for doc, command in commands:  # the ones not run elsewhere are plain commands this module can run
        assert doc in ELSEWHERE or command.startswith("python -m flexlab"), (doc, command)


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A short run folder and a 2-job sweep folder, for the docs' RUN_DIR and SWEEP_DIR."""
    root = tmp_path_factory.mktemp("docs")
    run_dir, sweep_dir = root / "run", root / "sweep"
    for args in (["+experiment=paper", "sim.T=2", "metrics.final_window_s=1", "run.figures=false",
                  f"hydra.run.dir={run_dir}"],
                 ["-m", "+experiment=paper", "sim.T=2", "metrics.final_window_s=1", "run.figures=false",
                  "controller.tau3=1,3", f"hydra.sweep.dir={sweep_dir}"]):
        done = subprocess.run([sys.executable, "-m", "flexlab", *args], cwd=ROOT, capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, done.stderr[-3000:]
    return {"RUN_DIR": str(run_dir), "SWEEP_DIR": str(sweep_dir), "DIR": str(root / "out"), "root": root}


@pytest.mark.slow
@pytest.mark.parametrize("doc, command", [c for c in doc_commands() if c[0] not in ELSEWHERE],
                         ids=lambda v: v if isinstance(v, str) and v.endswith(".md") else None)
def test_the_doc_command_runs(made, doc, command):
    """From the repository's top folder (the docs' relative paths are relative to it), a run's folder under
    the test's own temporary folder, so nothing is written into the checkout."""
    for placeholder in ("RUN_DIR", "SWEEP_DIR", "DIR"):  # whole words: RUN_DIR is not DIR
        command = re.sub(rf"\b{placeholder}\b", made[placeholder], command)
    words = shlex.split(command)[1:]
    args = shortened(command) if words[1] == "flexlab" else words  # flexlab.rerender takes a folder, no overrides
    assert args is not None, command
    if args[1] == "flexlab" and "--help" not in args and "--cfg" not in args:
        args = [*args, f"hydra.run.dir={made['root'] / re.sub(r'[^A-Za-z0-9]+', '_', command)[-60:]}"]
    done = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"{doc}: {command}\n{done.stderr[-3000:]}"
    if "--help" in args:
        assert "+experiment=" in done.stdout
    if "--csv" in args:
        assert (ROOT / made["RUN_DIR"] / "timeseries.csv").exists()


def test_the_python_example_of_docs_claims_runs(tmp_path):
    """docs/claims.md's "From Python" block, given what it names: a loop, a run's result, rows of y and yr for
    two runs, and how many samples each has."""
    import flexlab

    block = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "claims.md").read_text(), re.S)
    assert len(block) == 1
    outcome = flexlab.run(["+experiment=paper", "run.figures=false"])
    rows = np.vstack([outcome.result.signals["y"], outcome.result.signals["yr"]])
    namespace = {"loop": outcome.loop, "result": outcome.result, "values": np.stack([rows, rows]),
                 "lengths": np.array([rows.shape[1], rows.shape[1] - 600])}
    exec(compile(block[0], "docs/claims.md", "exec"), namespace)  # noqa: S102 - the documentation's own code
    spec = namespace["spec"]
    assert spec.signals == ("y", "yr")
    whole = spec.robustness(namespace["values"])
    assert whole.shape == (2,) and whole[0] == pytest.approx(spec.robustness_of(outcome.result))
    claimed = {c.id: c for c in outcome.claims}["P4"]
    assert spec.robustness_of(outcome.result) == pytest.approx(claimed.robustness)
    short = spec.robustness(namespace["values"], n_valid=namespace["lengths"])
    assert short[0] == pytest.approx(whole[0]) and short.shape == (2,)
