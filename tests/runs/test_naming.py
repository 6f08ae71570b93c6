"""Default run folders are named by what ran: the experiment and the options the command line chose."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from flexlab.runs.naming import folder_name


def test_the_name_is_the_experiment_then_the_chosen_options_in_group_order():
    assert folder_name("paper", ["+experiment=paper"]) == "paper"
    assert folder_name("paper", ["controller=eso", "sim.T=2", "scenario=noise"]) == "paper_noise_eso"
    assert folder_name("baselines", ["plant=quanser_rotflex", "+controller.c1=3"]) == "baselines_quanser_rotflex"


def test_a_swept_group_and_a_value_equal_to_the_name_are_left_out():
    assert folder_name("paper", ["controller=eso,nn_dsc", "plant=paper"]) == "paper"
    assert folder_name("paper", ["controller=choice(eso,nn_dsc)", "reference=glob(*)"]) == "paper"


def test_characters_a_folder_name_should_not_hold_are_replaced():
    assert folder_name("my run", ["controller=sub/eso"]) == "my-run_sub-eso"


@pytest.mark.slow  # a run in a subprocess
def test_a_run_of_another_controller_names_its_folder_after_it(tmp_path):
    done = subprocess.run([sys.executable, "-m", "flexlab", "+experiment=paper", "controller=eso", "sim.T=2",
                           "metrics.final_window_s=1", "run.figures=false"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    (folder,) = (tmp_path / "experiments" / "runs").iterdir()
    assert re.fullmatch(r"\d{4}-\d\d-\d\d_\d\d-\d\d-\d\d_paper_eso_\d+-[0-9a-f]{4}", folder.name), folder.name
