"""The falsification job's searches are the same on every backend, and a job killed mid-search resumes exactly."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from flexlab import config
from flexlab.jobs.falsify import search
from flexlab.jobs.falsify.journal import Journal
from flexlab.registry.rules import ConfigError
from flexlab.runs.runfiles import ROUNDS
from tests.support import ROOT
from tests.support.cli import run_flexlab
from tests.support.processes import kill_group, start_paused, wait_paused

TINY = ["+experiment=falsify", "sim.T=2", "metrics.final_window_s=1", "run.publish_dir=null", "falsify.budget=8",
        "falsify.repetitions=1", "falsify.batch=4", "falsify.radii=[0.5]", "falsify.spec=[P3,P4]",
        "falsify.method=[uniform,cmaes]", "falsify.stop=budget", "falsify.replays=0"]


def typed(*overrides):
    return config.to_typed(config.compose([*TINY, *overrides]))


@pytest.mark.slow
def test_local_processes_give_the_serial_search():
    serial = search.run(typed())
    processes = search.run(typed("falsify.backend=processes", "falsify.threads=1", "falsify.workers=2"))
    assert [s.method for s in processes.searches] == ["uniform", "cmaes"] * 2
    for a, b in zip(serial.searches, processes.searches):
        np.testing.assert_array_equal(a.points, b.points)
        np.testing.assert_array_equal(a.rho, b.rho)
    assert processes.at_start == serial.at_start


def test_a_journal_of_another_search_is_refused_and_a_torn_line_dropped(tmp_path):
    cfg = typed()
    journal = Journal(tmp_path, cfg)
    journal.append(0, np.array([[0.1, 0.2], [0.3, 0.4]]), np.array([0.5, -np.inf]), 0.01)
    journal.close()
    with (tmp_path / ROUNDS).open("a") as f:
        f.write('{"index": 0, "points": [[0.5')  # the kill came mid-line
    elsewhere = dataclasses.replace(cfg.falsify, threads=1, backend="processes", replays=3)  # the same search
    again = Journal(tmp_path, dataclasses.replace(cfg, falsify=elsewhere))
    [(points, rho, _)] = again.rounds(0)
    np.testing.assert_array_equal(points, [[0.1, 0.2], [0.3, 0.4]])
    np.testing.assert_array_equal(rho, [0.5, -np.inf])
    again.close()
    assert (tmp_path / ROUNDS).read_text().endswith("\n")
    with pytest.raises(ConfigError, match=f"its {ROUNDS} records another search"):
        Journal(tmp_path, dataclasses.replace(cfg, falsify=dataclasses.replace(cfg.falsify, seed=1)))


@pytest.mark.slow
def test_a_job_killed_mid_search_resumes_to_the_uninterrupted_result(tmp_path):
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    done = run_flexlab(*TINY, run_dir=whole, timeout=600)
    assert done.returncode == 0, done.stderr
    assert not (whole / ROUNDS).exists()  # a complete job's journal goes
    for k, stage in enumerate(["round:1:4", "round:1:8"]):  # SIGKILL after the CMA-ES search's 1st round, then 2nd
        announce = tmp_path / f"paused{k}"
        proc = start_paused([*TINY, f"hydra.run.dir={killed}"], ROOT, stage, announce)
        wait_paused(proc, announce)
        kill_group(proc)
        indices = [json.loads(line).get("index") for line in (killed / ROUNDS).read_text().splitlines()[1:]]
        assert indices == [0, 1] if k == 0 else [0, 1, 1]  # the rerun ran no round on record again
    done = run_flexlab(*TINY, run_dir=killed, timeout=600)
    assert done.returncode == 0, done.stderr
    a, b = (pd.read_csv(folder / "searches.csv").drop(columns="wall_s") for folder in (whole, killed))
    pd.testing.assert_frame_equal(a, b)
