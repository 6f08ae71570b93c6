"""The README's commands leave a fresh clone clean: a run writes only into its own folder.

The commands are read from README.md's ```bash blocks at test time, shortened where they allow it
(2-s horizon, no per-job figures, tiny robustness grids and scenario lists, 2 Monte Carlo samples in the
job's process, 2-trial tuning searches, one 20-simulation falsification repetition, a 2-setting semiglobal search at one radius, a
100-run benchmark Monte Carlo), so a new command in the README is tested too.  Skipped,
each for a reason: the Ray and SLURM launcher lines (a Ray instance is slow to start, the others need
a cluster); the full benchmark (`python -m flexlab.bench`, minutes; its `--quick` form runs); the README's
9-job example sweep, since the sweep that matters is one with a publish folder: the ablations,
a README table rather than a bash block, so one runs here on a 2-job grid; `pip` and `pytest`.
"""

from __future__ import annotations

import re
import shlex

import pytest

from flexlab.bench.run import SECTIONS
from tests.support.clone import porcelain, run, snapshot_clone

SHORT = ["sim.T=2", "metrics.final_window_s=1", "run.figures=false"]
SKIPPED = {"hydra/launcher=ray_local": "starting a Ray instance is slow",
           "hydra/launcher=ray_cluster": "needs a Ray cluster",
           "hydra/launcher=slurm": "needs SLURM",
           "controller.c1=3.5,4.5,5.5 controller.tau4=1,2,3": "9 jobs; the ablation below is the sweep that publishes",
           "RUN_A RUN_B": "placeholders for two run folders; tests/report/test_runs_compared.py runs the command"}
EXTRA = ["python -m flexlab -m +experiment=ablate_tau controller.tau3=1,3 controller.tau4=2"]
# Per experiment, what makes it small (a value the README sets is replaced, not given twice).
_GRID = ["comparison.mismatch=[0.1]"]
SMALLER = {
    "baselines": [*_GRID, "comparison.mismatch_params=[MgL]"],
    "baselines_quanser": [*_GRID, "comparison.mismatch_params=[MgL]"],
    "baselines_twolink": [*_GRID, "comparison.mismatch_params=[k]"],
    "scenarios": [*_GRID, "comparison.mismatch_params=[K]", "comparison.scenarios=[nominal,sampled_200hz]"],
    "montecarlo": ["montecarlo.samples=2", "montecarlo.workers=1"],
    "montecarlo_params": ["montecarlo.samples=2", "montecarlo.workers=1"],
    "tune": ["tune.trials=2", "tune.startup_trials=1"],
    "falsify": ["falsify.repetitions=1", "falsify.budget=30"],  # 30: room for a documented falsify.refine=20
    "semiglobal": ["semiglobal.radii=[0.5]", "semiglobal.outer_trials=2", "semiglobal.budget=10"],
    "falsify_schemes": ["falsify.repetitions=1", "falsify.method=[uniform,cmaes]", "falsify.budget=20"],
    "fair_comparison": ["fair.cases=[{label: paper, experiment: baselines, budgets: [15.5], "
                        "overrides: ['comparison.mismatch=[0.2]']}]", "fair.trials=2", "fair.startup_trials=1"],
}


def readme_commands(readme: str) -> list[str]:
    """Every ``python -m flexlab...`` line of the README's bash blocks, comments removed."""
    lines = [line.split("#", 1)[0].strip() for block in re.findall(r"```bash\n(.*?)```", readme, re.S)
             for line in block.splitlines()]
    return [line for line in lines if line.startswith("python -m flexlab")]


def shortened(command: str) -> list[str] | None:
    """The command's arguments (after ``python``) with short-horizon overrides; None if it is skipped."""
    args = shlex.split(command)[1:]  # as the shell splits it (a quoted override is one argument)
    if any(key in command for key in SKIPPED) or args == ["-m", "flexlab.bench"]:
        return None
    if args[1] == "flexlab.bench":
        return [*args, "--mc-runs", "100"]
    if args[1] == "flexlab.runs":  # reads run folders, runs none: as the README writes it
        return args
    if "--cfg" in args:
        return args
    experiment = next((a.split("=", 1)[1] for a in args if a.startswith("+experiment=")), None)
    extra = [*SHORT, *SMALLER.get(experiment, [])]
    keys = {o.split("=", 1)[0] for o in extra}
    return [*(a for a in args if a.split("=", 1)[0] not in keys), *extra]


@pytest.fixture(scope="module")
def clone(tmp_path_factory):
    return snapshot_clone(tmp_path_factory.mktemp("clean") / "flexlab")


def test_readme_commands_are_found(clone):
    commands = readme_commands((clone / "README.md").read_text())
    assert "python -m flexlab +experiment=paper" in commands
    assert any(c.startswith("python -m flexlab -m ") for c in commands)
    assert "python -m flexlab.bench --quick" in commands


@pytest.mark.slow
def test_readme_commands_leave_the_clone_clean(clone):
    assert porcelain(clone) == ""
    commands = readme_commands((clone / "README.md").read_text()) + EXTRA
    ran = 0
    for command in commands:
        args = shortened(command)
        if args is None:
            continue
        out = run(*args, cwd=clone)
        assert out.returncode == 0, f"{command}:\n{out.stderr[-3000:]}"
        assert porcelain(clone) == "", f"{command} changed the clone:\n{porcelain(clone)}"
        if args[1] == "flexlab.bench":
            assert "quick (smoke) run" in out.stdout and "quick (smoke) run" in out.stderr
            n = len(SECTIONS)
            assert f"flexlab.bench: [1/{n}] build done in" in out.stderr and f"[{n}/{n}] sweeps done in" in out.stderr
            assert "published" not in out.stderr
        ran += 1
    assert ran >= 24
    refused = run("-m", "flexlab.bench", "--quick", "--publish", cwd=clone)
    assert refused.returncode == 2 and "--quick numbers are a smoke run" in refused.stderr
