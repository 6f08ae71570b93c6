"""flexlab installs like any package: the wheel carries the code, the C sources and every config.

The wheel is built from a clean clone of this checkout (``pip wheel --no-deps``, no build isolation so
no network is needed) and installed into a fresh venv whose only other packages are this venv's
dependencies (a view of its site-packages without the editable flexlab), then run from an empty
folder: the same numbers as the editable install's run, and a user's config folder works on top.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import pandas as pd
import pytest

from flexlab.runs import provenance, runfiles
from tests.support import ROOT
from tests.support.clone import snapshot_clone

SHORT = ["+experiment=paper", "sim.T=2", "metrics.final_window_s=1"]
DATA_SUFFIXES = {".yaml", ".c", ".h"}


def folders(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.is_dir() and p.name != "__pycache__")


def expected_packages() -> set[str]:
    """Every folder under flexlab/ and conf/, as the package name it has in an installed flexlab, and the
    sweeper and launcher under hydra_plugins/ (a namespace package: its own folder is not one)."""
    names = {"flexlab", "flexlab.conf"}
    names |= {".".join(("flexlab", *p.relative_to(ROOT / "flexlab").parts)) for p in folders(ROOT / "flexlab")}
    names |= {".".join(("flexlab.conf", *p.relative_to(ROOT / "conf").parts)) for p in folders(ROOT / "conf")}
    names |= {".".join(("hydra_plugins", *p.relative_to(ROOT / "hydra_plugins").parts))
              for p in folders(ROOT / "hydra_plugins")}
    return names


def test_pyproject_lists_every_package_and_maps_conf():
    tool = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(tool["packages"])
    expected = expected_packages()
    assert not expected - listed, f"add to [tool.setuptools] packages in pyproject.toml: {sorted(expected - listed)}"
    assert not listed - expected, f"no such folder for these packages: {sorted(listed - expected)}"
    assert tool["package-dir"] == {"flexlab.conf": "conf"}
    assert not any("py.typed" in v for values in tool["package-data"].values() for v in values)


def shipped(root: Path) -> set[str]:
    """The files a wheel must hold, as paths inside it: every module, C source and config."""
    files = {f"flexlab/{p.relative_to(root / 'flexlab').as_posix()}" for p in (root / "flexlab").rglob("*")
             if p.is_file() and (p.suffix == ".py" or p.suffix in DATA_SUFFIXES) and "__pycache__" not in p.parts}
    files |= {f"flexlab/conf/{p.relative_to(root / 'conf').as_posix()}" for p in (root / "conf").rglob("*")
              if p.suffix in {".py", ".yaml"} and "__pycache__" not in p.parts}
    files |= {p.relative_to(root).as_posix() for p in (root / "hydra_plugins").rglob("*.py")
              if "__pycache__" not in p.parts}
    return files


def deps_view(folder: Path) -> Path:
    """This venv's site-packages without flexlab (the editable install): the dependencies alone."""
    site = Path(sysconfig.get_paths()["purelib"])
    folder.mkdir()
    for entry in site.iterdir():
        if not entry.name.startswith(("flexlab", "__editable__")):
            (folder / entry.name).symlink_to(entry)
    return folder


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(python of a fresh venv with the wheel installed, the wheel, the clone it was built from)."""
    tmp = tmp_path_factory.mktemp("wheel")
    clone = snapshot_clone(tmp / "src")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                    "-w", str(tmp / "dist"), str(clone)], check=True, capture_output=True, text=True)
    wheel = next((tmp / "dist").glob("flexlab-*.whl"))
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    (site / "_flexlab_test_deps.pth").write_text(f"{deps_view(tmp / 'deps')}\n")
    # --target: install into the venv without pip looking at (or touching) this venv's editable flexlab.
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-index", "--target", str(site),
                    str(wheel)], check=True, capture_output=True, text=True)
    return python, wheel, clone


def run_in(python: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    cwd.mkdir(parents=True, exist_ok=True)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "FLEXLAB_PLUGINS")}
    out = subprocess.run([str(python), *args], cwd=cwd, capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, f"{args}:\n{out.stdout[-2000:]}\n{out.stderr[-3000:]}"
    return out


def only_run(folder: Path) -> Path:
    runs = list((folder / "experiments" / "runs").iterdir())
    assert len(runs) == 1, runs
    return runs[0]


@pytest.mark.slow
def test_the_wheel_holds_code_c_sources_and_every_config(installed):
    _, wheel, clone = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    missing = shipped(clone) - names
    assert not missing, f"not in the wheel: {sorted(missing)}"
    assert "flexlab/conf/experiment/paper.yaml" in names and "flexlab/sim/c/rk4.c" in names
    assert not any(n.endswith("py.typed") for n in names)
    entry_points = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    assert "[console_scripts]\nflexlab = flexlab.__main__:cli" in zipfile.ZipFile(wheel).read(entry_points).decode()


@pytest.mark.slow
def test_the_installed_wheel_runs_from_any_folder_with_the_editable_numbers(installed, tmp_path):
    python, _, _ = installed
    where = run_in(python, tmp_path / "probe", "-c", "import flexlab, flexlab.config as c; "
                   "print(flexlab.__file__); print(c.CONF_DIR)").stdout.split()
    site = python.parents[1]
    assert all(Path(p).is_relative_to(site) for p in where), where  # nothing from the source tree
    assert Path(where[1]).name == "conf" and Path(where[1]).parent.name == "flexlab"

    run_in(python, tmp_path / "wheel_run", "-m", "flexlab", *SHORT)
    run_in(Path(sys.executable), tmp_path / "editable_run", "-m", "flexlab", *SHORT)
    wheel, editable = only_run(tmp_path / "wheel_run"), only_run(tmp_path / "editable_run")
    assert provenance.comparable(runfiles.read_json(wheel / runfiles.METRICS)) == \
        provenance.comparable(runfiles.read_json(editable / runfiles.METRICS))
    assert runfiles.read_json(wheel / runfiles.CLAIMS) == runfiles.read_json(editable / runfiles.CLAIMS)
    pd.testing.assert_frame_equal(pd.read_parquet(wheel / runfiles.TIMESERIES),
                                  pd.read_parquet(editable / runfiles.TIMESERIES))
    assert runfiles.read_json(wheel / runfiles.PROVENANCE)["config_hash"] == \
        runfiles.read_json(editable / runfiles.PROVENANCE)["config_hash"]


@pytest.mark.slow
def test_the_installed_wheel_lists_and_runs_a_users_config_folder(installed, tmp_path):
    python, _, clone = installed
    mine = f"hydra.searchpath=[file://{clone / 'docs' / 'examples' / 'my_conf'}]"
    page = run_in(python, tmp_path / "help", "-m", "flexlab", mine, "--help").stdout
    assert "  paper " in page and "  my_eso_study " in page and "  eso_fast " in page
    code = ("import flexlab\n"
            f"o = flexlab.run([{mine!r}, '+experiment=my_eso_study', 'sim.T=2', 'metrics.final_window_s=1'])\n"
            "o.write('out')\n"
            "back = flexlab.load('out')\n"
            "print(back.cfg.controller.name, back.cfg.controller.omega0, back.metrics['status'])\n")
    assert run_in(python, tmp_path / "api", "-c", code).stdout.split() == ["eso", "80.0", "ok"]


def test_ci_installs_and_tests_exactly_as_the_readme_says():
    """.ci/run's commands after its venv are the README's set-up install and its test command, nothing else
    (no pip upgrade): CI installs with a fresh venv's own pip, as a new user does."""
    readme = (ROOT / "README.md").read_text()
    setup = readme.split("## Set-up", 1)[1].split("\n## ", 1)[0]
    blocks = [[line for line in block.splitlines() if line.strip()] for block in re.findall(r"```bash\n(.*?)```", setup, re.S)]
    install, test = blocks[0][0], blocks[1][0]
    assert install.startswith("pip install") and test == "python -m pytest -q", blocks
    ci = [line for line in (ROOT / ".ci" / "run").read_text().splitlines() if line and not line.startswith("#")]
    after_venv = ci[ci.index(". .ci-venv/bin/activate") + 1:]
    assert after_venv == [install, test], ci

