"""On Ray: sweeps (flexlab's launcher, on a local instance and a cluster by address), the Monte Carlo job and a
falsification search.

The cluster is one ``ray start --head`` on loopback for the module (tests/support/ray_head.py, ~15 s to
start), reached by address as a user reaches theirs: ``hydra/launcher=ray_cluster
hydra.launcher.ray.init.address=HOST:PORT`` and ``montecarlo.ray_address=HOST:PORT``.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pandas as pd
import pytest
import yaml

from flexlab import config
from flexlab.jobs.montecarlo import runner
from flexlab.runs import runfiles
from tests.support.ray_head import LOOPBACK, free_port, ray_head
from tests.support.sweep import TINY, flexlab

pytestmark = pytest.mark.slow  # every test here runs flexlab in subprocesses or sweeps

MC = ["+experiment=montecarlo", "sim.T=2", "metrics.final_window_s=1", "run.publish_dir=null",
      "sim.divergence_bound=50", "montecarlo.samples=3", "montecarlo.radii=[0.01,10.0]", "montecarlo.block=2"]


@pytest.fixture(scope="module")
def cluster():
    with ray_head(cpus=2) as address:
        yield address


def on_loopback(*args: str, cwd, timeout: float = 240) -> subprocess.CompletedProcess:
    """``python -m flexlab ARGS`` with Ray kept on loopback, as the test cluster is (tests/support/ray_head.py)."""
    cmd = [sys.executable, "-m", "flexlab", *args]
    out = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout, env={**os.environ, **LOOPBACK})
    assert out.returncode == 0, f"{' '.join(cmd)} failed:\n{out.stdout[-3000:]}\n{out.stderr[-5000:]}"
    return out


def printed(out: subprocess.CompletedProcess) -> str:
    return out.stdout + out.stderr


def job_meta(folder) -> dict:
    """hydra.job of a job folder's saved Hydra config."""
    return yaml.safe_load((folder / ".hydra" / "hydra.yaml").read_text())["hydra"]["job"]


def test_a_sweep_on_a_local_instance_then_resumed_on_the_cluster_then_with_nothing_left(tmp_path, cluster):
    """One sweep folder, as a user grows a sweep: jobs 0 and 1 on a local Ray instance; then 0, 1 and 2 on
    the cluster by address (0 and 1 skipped, 2 run by a cluster worker, which starts in the head's folder,
    not this one: the sweep folder is given relative); then once more, with nothing left: Ray not started."""
    sweep = tmp_path / "sweep"
    local = flexlab("-m", *TINY, "controller.c1=4,5", "hydra/launcher=ray_local", "hydra.launcher.ray.init.num_cpus=2",
                    "hydra.sweep.dir=sweep", cwd=tmp_path, timeout=240)
    said = printed(local)
    assert "Ray Launcher is launching 2 jobs" in said and "Started a local Ray instance" in said
    table = pd.read_csv(sweep / runfiles.SUMMARY_CSV)
    assert list(table["controller.c1"]) == [4, 5] and (table["status"] == "ok").all()
    assert table["max_abs_s1_final"].notna().all()

    grown = ["-m", *TINY, "controller.c1=4,5,6", "hydra/launcher=ray_cluster", f"hydra.launcher.ray.init.address={cluster}",
             "hydra.sweep.dir=sweep"]
    said = printed(on_loopback(*grown, cwd=tmp_path))
    assert "Ray Launcher is launching 1 jobs" in said and "\t#2 : " in said and "\t#0 : " not in said
    assert f"Connecting to existing Ray cluster at address: {cluster}" in said and "local Ray instance" not in said
    assert said.count("skipped (not started)") == 2
    table = pd.read_csv(sweep / runfiles.SUMMARY_CSV)
    assert list(table["controller.c1"]) == [4, 5, 6] and (table["status"] == "ok").all()
    assert all(runfiles.RunFolder(sweep / str(n)).complete_hash() for n in (0, 1, 2))
    # Hydra's joblib launcher's numbering and ids (<job name>_<n>), on both
    assert [(job_meta(sweep / str(n))["num"], job_meta(sweep / str(n))["id"]) for n in (0, 1, 2)] == \
        [(0, "flexlab_0"), (1, "flexlab_1"), (2, "flexlab_2")]

    said = printed(on_loopback(*grown, cwd=tmp_path))
    assert said.count("skipped (not started)") == 3 and "Ray Launcher" not in said and "Ray cluster" not in said


def test_montecarlo_on_the_cluster_gives_the_local_rows(tmp_path, cluster):
    local = tmp_path / "local.parquet"
    runner.run(config.to_typed(config.compose([*MC, "montecarlo.workers=1"])), local, progress=False)
    on_loopback(*MC, "montecarlo.backend=ray", f"montecarlo.ray_address={cluster}",
                f"hydra.run.dir={tmp_path / 'ray'}", "run.figures=false", cwd=tmp_path)
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "ray" / runfiles.SAMPLES), pd.read_parquet(local))


def test_a_job_whose_ray_worker_died_is_recorded_failed_and_the_sweep_goes_on(tmp_path):
    """What Ray raises for a task whose worker died (WorkerCrashedError) becomes the job's failure record."""
    import types

    import ray
    from hydra.core.utils import JobStatus
    from omegaconf import OmegaConf

    from hydra_plugins.flexlab_launch.ray_launcher import RayLauncher

    def get(ref):
        raise ray.exceptions.WorkerCrashedError()

    launcher = RayLauncher(OmegaConf.create({"init": {"address": None}, "remote": {}}))
    launcher.config = OmegaConf.create({"hydra": {"sweep": {"dir": str(tmp_path)}, "job": {"name": "flexlab"}},
                                        "run": {"name": "paper"}})
    launcher._ray = types.SimpleNamespace(get=get, exceptions=ray.exceptions)
    back = launcher._result(object(), 3, ["controller.c1=4"])
    assert back.status == JobStatus.COMPLETED and back.return_value is None  # the sweep goes on to its report
    folder = runfiles.RunFolder(tmp_path / "3")
    metrics = runfiles.read_json(folder.metrics)
    assert metrics["status"] == "error" and "WorkerCrashedError" in metrics["message"]
    assert folder.complete_hash() is None  # a resume runs it again


def refused(tmp_path, *args: str, hide_ray: bool = False) -> str:
    """``python -m flexlab -m ARGS`` refused: its one stderr line; no sweep folder made."""
    code = ("import runpy, sys\n" + ("sys.modules['ray'] = None\n" if hide_ray else "")
            + f"sys.argv = ['flexlab', '-m', *{list(args)!r}, 'hydra.sweep.dir={tmp_path / 'sweep'}']\n"
            "runpy.run_module('flexlab', run_name='__main__')\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr[-3000:]
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr[-3000:]
    assert not (tmp_path / "sweep").exists()
    return lines[0]


@pytest.mark.parametrize("launcher", ["ray_local", "ray_cluster"])
def test_a_ray_launcher_without_ray_names_the_extra(tmp_path, launcher):
    line = refused(tmp_path, f"hydra/launcher={launcher}", *TINY, hide_ray=True)
    assert f"hydra/launcher = '{launcher}'" in line and "pip install 'flexlab[ray]'" in line


def test_a_cluster_address_where_nothing_answers_is_refused_at_once(tmp_path):
    address = f"127.0.0.1:{free_port()}"  # a loopback port nothing listens on
    line = refused(tmp_path, "hydra/launcher=ray_cluster", f"hydra.launcher.ray.init.address={address}", *TINY)
    assert f"hydra.launcher.ray.init.address = '{address}'" in line and "no Ray cluster could be reached" in line


def test_a_falsification_search_on_the_cluster_is_the_serial_one(tmp_path, cluster):
    job = ["+experiment=falsify", "sim.T=2", "metrics.final_window_s=1", "run.publish_dir=null", "falsify.budget=6",
           "falsify.repetitions=1", "falsify.batch=3", "falsify.radii=[0.5]", "falsify.spec=[P4]",
           "falsify.method=[sobol,cmaes]", "falsify.stop=budget", "falsify.replays=0", "run.figures=false"]
    on_loopback(*job, f"hydra.run.dir={tmp_path / 'serial'}", cwd=tmp_path)
    on_loopback(*job, "falsify.backend=ray", f"falsify.ray_address={cluster}", "falsify.threads=1",
                f"hydra.run.dir={tmp_path / 'ray'}", cwd=tmp_path)
    serial, ray = (pd.read_csv(tmp_path / name / runfiles.SEARCHES).drop(columns="wall_s") for name in ("serial", "ray"))
    pd.testing.assert_frame_equal(serial, ray)
