"""The ``flexlab`` command: ``python -m flexlab`` under a name of its own, and Hydra's shell completion for it.

Hydra's bash completion script (``flexlab --shell-completion install=bash``) calls the program with
``-sc query=bash`` and the command line so far in ``COMP_LINE``, and offers what it prints; the
queries here are those calls, and one test runs the installed script itself in bash.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from flexlab.runs import runfiles
from flexlab.config.schema import SimConfig

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"
FLEXLAB = Path(sys.executable).with_name("flexlab")  # this venv's console script (pyproject.toml [project.scripts])
TINY = ["+experiment=paper", "sim.T=2", "metrics.final_window_s=1", "run.figures=false"]
SCHEMA_SUFFIX = "_schema"  # ConfigStore entries beside a group's options; Hydra's completion lists them too


def run(program: list[str], *args: str, cwd: Path, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run([*program, *args], cwd=cwd, capture_output=True, text=True, timeout=180,
                          env={**os.environ, "PATH": f"{FLEXLAB.parent}{os.pathsep}{os.environ['PATH']}", **env})


def command(*args: str, cwd: Path = ROOT, **env: str) -> subprocess.CompletedProcess:
    return run([str(FLEXLAB)], *args, cwd=cwd, **env)


def python_m(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return run([sys.executable, "-m", "flexlab"], *args, cwd=cwd)


def query(line: str) -> list[str]:
    """What Hydra's bash completion offers after ``line`` (the call its script makes)."""
    out = command("-sc", "query=bash", COMP_LINE=line, COMP_POINT=str(len(line)))
    assert out.returncode == 0 and not out.stderr.strip(), out.stderr[-3000:]
    return out.stdout.split()


def options(group: str) -> set[str]:
    return {p.stem for p in (CONF / group).glob("*.yaml")}


def test_the_command_is_declared_and_installed():
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts == {"flexlab": "flexlab.__main__:cli"}
    assert FLEXLAB.is_file(), f"{FLEXLAB} missing: install again (pip install -e '.[test]')"


@pytest.mark.slow
def test_the_command_runs_as_python_m_does(tmp_path):
    ours, theirs = command(*TINY, f"hydra.run.dir={tmp_path / 'a'}"), python_m(*TINY, f"hydra.run.dir={tmp_path / 'b'}")
    assert ours.returncode == theirs.returncode == 0, ours.stderr[-3000:]
    assert ours.stdout.replace(str(tmp_path / "a"), "RUN") == theirs.stdout.replace(str(tmp_path / "b"), "RUN")
    assert runfiles.RunFolder(tmp_path / "a").complete_hash() == runfiles.RunFolder(tmp_path / "b").complete_hash()
    for bad in (["plant=foo"], [*TINY, "sim.dt=-1"]):  # a composition error, a value out of range
        ours, theirs = command(*bad, f"hydra.run.dir={tmp_path / 'c'}"), python_m(*bad, f"hydra.run.dir={tmp_path / 'c'}")
        assert ours.returncode == theirs.returncode == 2
        assert ours.stderr == theirs.stderr and len(ours.stderr.strip().splitlines()) == 1, ours.stderr
    assert command("--help").stdout == python_m("--help").stdout


def test_completion_offers_the_experiments():
    assert set(query("flexlab +experiment=")) == {f"+experiment={name}" for name in options("experiment")}
    assert query("flexlab -m +experiment=abl") == sorted(f"+experiment={n}" for n in options("experiment")
                                                         if n.startswith("abl"))


@pytest.mark.parametrize("group", ["controller", "plant", "scenario"])
def test_completion_offers_a_groups_options(group):
    offered = {word.split("=", 1)[1] for word in query(f"flexlab {group}=")}
    assert options(group) <= offered
    assert all(name in options(group) or name.endswith(SCHEMA_SUFFIX) for name in offered), offered


@pytest.mark.slow
def test_completion_offers_the_launchers_and_the_keys_of_the_composed_config():
    assert {f"hydra/launcher={n}" for n in ("local", "ray_local", "ray_cluster", "slurm")} <= \
        set(query("flexlab -m hydra/launcher="))
    nested = {f.name for f in dataclasses.fields(SimConfig) if isinstance(getattr(SimConfig(), f.name), dict)}
    assert nested == {"divergence_bounds"}  # a mapping completes to its keys, a value to '='
    assert set(query("flexlab +experiment=paper sim.")) == {f"sim.{f.name}{'.' if f.name in nested else '='}"
                                                           for f in dataclasses.fields(SimConfig)}
    assert set(query("flexlab controller=eso controller.ome")) == {"controller.omega0=", "controller.omegac="}


@pytest.mark.slow
def test_the_installed_bash_script_completes_the_command():
    script = command("--shell-completion", "install=bash")
    assert script.returncode == 0 and script.stdout.rstrip().endswith("-F hydra_bash_completion flexlab")
    tab = script.stdout + '''
tab() {  # what bash sets before it calls the completion function, for the line typed so far
  COMP_LINE="$1"; COMP_POINT=${#COMP_LINE}; read -ra COMP_WORDS <<< "$COMP_LINE"
  COMP_CWORD=$(( ${#COMP_WORDS[@]} - 1 ))
  COMPREPLY=(); hydra_bash_completion; printf '%s\\n' "${COMPREPLY[@]}"; echo ---
}
tab "flexlab +experiment=pa"
tab "flexlab +experiment=paper controller=nn_dsc_t"
'''
    out = run(["bash", "-c", tab], cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split("---\n")[:2] == ["+experiment=paper\n",
                                             "controller=nn_dsc_tied\ncontroller=nn_dsc_tuned_15.5\n"
                                             "controller=nn_dsc_twolink\n"]


def test_python_m_refuses_to_install_completion_and_names_the_command():
    for asked in ("install=bash", "uninstall=bash"):
        out = python_m("--shell-completion", asked)
        assert out.returncode == 2 and not out.stdout
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and f'eval "$(flexlab --shell-completion {asked})"' in lines[0], out.stderr
