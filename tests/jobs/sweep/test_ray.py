"""A tiny multirun through Hydra's Ray launcher on a local Ray instance (loopback, 2 CPUs)."""

from __future__ import annotations

import pytest
import pandas as pd

from flexlab.runs import runfiles
from tests.support.sweep import TINY, flexlab

pytestmark = pytest.mark.slow  # every test here runs flexlab in subprocesses or sweeps


def test_ray_local_sweep(tmp_path):
    sweep = tmp_path / "sweep"
    out = flexlab("-m", *TINY, "controller.c1=4,5", "hydra/launcher=ray_local",
                  "hydra.launcher.ray.init.num_cpus=2", f"hydra.sweep.dir={sweep}", cwd=tmp_path, timeout=150)
    assert "Ray Launcher is launching 2 jobs" in out.stdout + out.stderr
    table = pd.read_csv(sweep / runfiles.SUMMARY_CSV)
    assert list(table["controller.c1"]) == [4, 5] and (table["status"] == "ok").all()
    assert table["max_abs_s1_final"].notna().all()
    assert all(runfiles.RunFolder(sweep / str(n)).complete_hash() for n in (0, 1))
