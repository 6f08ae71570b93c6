"""``python -m flexlab --help`` lists every experiment and option with its own description; a launcher whose
optional plugin is missing names the extra to install, in one line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from flexlab.jobs import usage
from tests.support import ROOT

CONF = ROOT / "conf"
EXAMPLE = ROOT / "docs" / "examples" / "my_conf"


def flexlab(*args: str, cwd: Path, block: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    """``python -m flexlab ARGS`` in ``cwd``; ``block``: plugin modules made unimportable, as if not installed."""
    code = ("import runpy, sys\n"
            f"for name in {list(block)!r}:\n    sys.modules[name] = None\n"
            f"sys.argv = ['flexlab', *{list(args)!r}]\n"
            "runpy.run_module('flexlab', run_name='__main__')\n")
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=120)


def sections(text: str) -> dict[str, list[str]]:
    """Title of each block of the help page -> its indented lines."""
    out, title = {}, None
    for line in text.splitlines():
        if line and not line.startswith(" "):
            title = line.split(" (")[0].rstrip(":")
            out[title] = []
        elif line.startswith("  ") and title is not None:
            out[title].append(line.strip())
    return out


def option_files(root: Path) -> dict[str, list[Path]]:
    """Group -> its YAML options in a config folder (hydra's launchers aside)."""
    groups: dict[str, list[Path]] = {}
    for path in sorted(root.rglob("*.yaml")):
        group = path.parent.relative_to(root).as_posix()
        if group != "." and not group.startswith("hydra"):
            groups.setdefault(group, []).append(path)
    return groups


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    out = flexlab("--help", cwd=tmp_path_factory.mktemp("help"))
    assert out.returncode == 0, out.stderr
    return out.stdout


@pytest.mark.slow
def test_help_lists_every_experiment_and_option_with_its_first_comment(page):
    found = sections(page)
    groups = option_files(CONF)
    assert {"plant", "observer", "controller", "reference", "sim", "experiment"} <= set(groups)
    for group, files in groups.items():
        title = "Experiments" if group == "experiment" else group
        assert title in found, f"no section for {group}"
        listed = {line.split()[0]: line for line in found[title]}
        assert set(listed) == {p.stem for p in files}, group
        for path in files:
            described = usage.description(path.read_text())
            assert described and described in listed[path.stem], (group, path.stem, listed[path.stem])
    assert "_schema" not in page
    assert "paper *" in "\n".join(found["plant"]) and "nn_dsc *" in "\n".join(found["controller"])
    launchers = [line.split()[0] for line in found["Sweep launchers, with -m"]]
    assert {"local", "ray_local", "ray_cluster", "slurm"} <= set(launchers)  # local: the default (joblib, planned)
    assert "--cfg job" in page and "docs/" in page and "--hydra-help" in page


@pytest.mark.slow
def test_hydra_help_stays_hydras(tmp_path):
    out = flexlab("--hydra-help", cwd=tmp_path)
    assert out.returncode == 0 and out.stdout.startswith("Hydra (") and "== Flags ==" in out.stdout


@pytest.mark.slow
def test_help_lists_the_options_of_a_users_config_folder(tmp_path):
    out = flexlab(f"hydra.searchpath=[file://{EXAMPLE}]", "--help", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    found = sections(out.stdout)
    mine = next(line for line in found["Experiments"] if line.split()[0] == "my_eso_study")
    assert usage.description((EXAMPLE / "experiment" / "my_eso_study.yaml").read_text()) in mine
    assert any(line.split()[0] == "eso_fast" for line in found["controller"])
    assert any(line.split()[0] == "paper" for line in found["Experiments"])  # flexlab's own are still there


def test_every_config_file_opens_with_a_description():
    for path in sorted(CONF.rglob("*.yaml")) + sorted(EXAMPLE.rglob("*.yaml")):
        assert usage.description(path.read_text()), f"{path} opens without a describing comment line"


def test_description_is_the_opening_comments_first_sentence():
    text = ("# @package _global_\n# The paper's run (Sec. 5): e.g. the printed values. More here\n"
            "# and here.\ndefaults: []\n")
    assert usage.description(text) == "The paper's run (Sec. 5): e.g. the printed values."
    assert usage.description("# One line without a full stop\n#   python -m flexlab x=1\na: 1\n") == \
        "One line without a full stop"
    assert usage.description("a: 1\n# a comment after the first key\n") == ""
    long = usage.description("# " + "word " * 40 + "end.\n")
    assert len(long) <= usage.WIDTH + 2 and long.endswith("…")


@pytest.mark.slow
@pytest.mark.parametrize("launcher, extra, plugin", [
    ("slurm", "slurm", "hydra_plugins.hydra_submitit_launcher"),
    ("submitit_local", "slurm", "hydra_plugins.hydra_submitit_launcher"),
])  # ray_local, ray_cluster: flexlab's own launcher, which names the extra itself (tests/jobs/sweep/test_ray.py)
def test_a_launcher_without_its_plugin_names_the_extra(tmp_path, launcher, extra, plugin):
    out = flexlab("-m", f"hydra/launcher={launcher}", "+experiment=paper", "sim.T=1",
                  f"hydra.sweep.dir={tmp_path / 'sweep'}", cwd=tmp_path, block=(plugin,))
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and f"hydra/launcher={launcher}" in lines[0], out.stderr
    assert f"pip install 'flexlab[{extra}]'" in lines[0]
    assert not (tmp_path / "sweep").exists()
