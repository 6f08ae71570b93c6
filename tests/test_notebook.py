"""docs/examples/notebook.ipynb runs as written, in a kernel, and shows what it says it shows."""

from __future__ import annotations

import shutil

import nbformat
import pytest
from nbclient import NotebookClient

from flexlab.runs import runfiles
from tests.support import ROOT

NOTEBOOK = ROOT / "docs" / "examples" / "notebook.ipynb"


@pytest.mark.slow  # a kernel, a run, a comparison and a Monte Carlo study
def test_the_example_notebook_runs_and_shows_its_results(tmp_path):
    shutil.copy(NOTEBOOK, tmp_path / NOTEBOOK.name)
    notebook = nbformat.read(tmp_path / NOTEBOOK.name, as_version=4)
    NotebookClient(notebook, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    code = [c for c in notebook.cells if c.cell_type == "code"]
    shown = [next((o for o in c.outputs if o.output_type == "execute_result"), None) for c in code]
    assert "status `ok`" in shown[0].data["text/markdown"] and "| P1 |" in shown[0].data["text/markdown"]
    assert "<table>" in shown[0].data["text/html"]
    assert code[1].outputs[0].text.startswith("RunOutcome(paper: ok, max_abs_s1_final=")
    assert "image/png" in shown[2].data  # the figure outcome.plot() gave
    assert "| P8 |" in shown[3].data["text/markdown"]
    assert set(eval(shown[4].data["text/plain"])) == {"nn_dsc", "backstepping_state", "eso", "backstepping_observer"}  # noqa: S307
    assert runfiles.RunFolder(tmp_path / "notebook_runs" / "montecarlo").complete_hash() is not None
    assert "max_abs_s1_final" in shown[5].data["text/plain"]
