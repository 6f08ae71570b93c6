"""A run's folder: unique default names, one writer, umask, stale temporary files, one-line failures for
unwritable folders, and no process outliving a killed run."""

from __future__ import annotations

import os
import re
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from flexlab.runs import runfiles
from tests.support.processes import descendants, kill_group, start_paused, wait_dead, wait_paused

pytestmark = pytest.mark.slow  # every test here runs flexlab in subprocesses or sweeps

SHORT = ["+experiment=paper", "sim.T=2", "metrics.final_window_s=1"]


def flexlab(*args: str, cwd: Path, timeout: float = 180, **popen) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flexlab", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, **popen)


def test_default_folder_names_carry_the_process_id(tmp_path):
    """Two runs with one run.name started in the same second: each folder is named by its own process."""
    procs = [subprocess.Popen([sys.executable, "-m", "flexlab", "+experiment=observer_check"], cwd=tmp_path,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    for p in procs:
        assert p.wait(timeout=120) == 0, p.stderr.read()
    folders = sorted((tmp_path / "experiments" / "runs").iterdir())
    assert len(folders) == 2
    for proc in procs:
        mine = [f for f in folders if re.fullmatch(rf"\d{{4}}-\d\d-\d\d_\d\d-\d\d-\d\d_observer_check_{proc.pid}-[0-9a-f]{{4}}",
                                                     f.name)]
        assert len(mine) == 1, (proc.pid, folders)
        assert runfiles.read_json(runfiles.RunFolder(mine[0]).provenance)["complete"] is True


def test_a_second_run_into_a_folder_being_written_exits_2(tmp_path):
    run = tmp_path / "run"
    first = start_paused([*SHORT, "run.figures=false", f"hydra.run.dir={run}"], tmp_path, "wrote:metrics.json",
                         tmp_path / "paused")
    try:
        pid = wait_paused(first, tmp_path / "paused")
        recorded = (run / ".hydra" / "overrides.yaml").read_text()
        second = flexlab(*SHORT, "sim.T=3", f"hydra.run.dir={run}", cwd=tmp_path)
        assert second.returncode == 2
        assert second.stderr == (f"flexlab: {run} is being written by another process (pid {pid}); "
                                 "wait for it or choose another hydra.run.dir\n")
        assert (run / ".hydra" / "overrides.yaml").read_text() == recorded  # the first run's record is intact
    finally:
        kill_group(first)


def test_outputs_honour_the_umask(tmp_path):
    run = tmp_path / "run"
    out = flexlab(*SHORT, f"hydra.run.dir={run}", cwd=tmp_path, preexec_fn=lambda: os.umask(0o002))
    assert out.returncode == 0, out.stderr
    files = [run / n for n in (runfiles.METRICS, runfiles.REPORT, runfiles.TIMESERIES, runfiles.PROVENANCE)]
    files += sorted(run.joinpath(runfiles.FIGURES).glob("*.png"))
    assert len(files) > 6
    assert {p.name: oct(stat.S_IMODE(p.stat().st_mode)) for p in files} == {p.name: "0o664" for p in files}


def test_temporary_files_of_a_killed_run_are_removed_by_the_next(tmp_path):
    run = tmp_path / "run"
    first = start_paused([*SHORT, f"hydra.run.dir={run}"], tmp_path, "writing:fig3_x2.png", tmp_path / "paused")
    try:
        wait_paused(first, tmp_path / "paused")
    finally:
        kill_group(first)  # the run stopped with fig3's temporary copy written, not yet renamed
    left = sorted(p.relative_to(run) for p in run.rglob("*.tmp"))
    left_over = run / ".metrics.json.abc123.tmp"
    left_over.write_text("{")
    assert left  # the kill did leave temporary files
    out = flexlab(*SHORT, f"hydra.run.dir={run}", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert not list(run.rglob("*.tmp"))
    assert runfiles.RunFolder(run).complete_hash()


def test_the_figure_process_dies_with_its_run(tmp_path):
    run = tmp_path / "run"
    # fig2_x1.png is drawn by the forked half (flexlab.report.figures.write_figures), which stops there.
    proc = start_paused([*SHORT, f"hydra.run.dir={run}"], tmp_path, "wrote:fig2_x1.png", tmp_path / "paused")
    try:
        child = wait_paused(proc, tmp_path / "paused")
        assert child != proc.pid and child in descendants(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)  # the run only, not its process group
        proc.wait()
        assert not wait_dead({child}), "the figure process outlived its run"
    finally:
        kill_group(proc)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_monte_carlo_workers_die_with_the_job(tmp_path, sig):
    args = ["+experiment=montecarlo", "sim.T=2", "metrics.final_window_s=1", "montecarlo.radii=[0.1]",
            "montecarlo.samples=40", "montecarlo.workers=2", "montecarlo.flush_every=1", f"hydra.run.dir={tmp_path / 'mc'}"]
    proc = start_paused(args, tmp_path, "row:samples.parquet", tmp_path / "paused")  # the job, after its first row
    try:
        assert wait_paused(proc, tmp_path / "paused") == proc.pid
        workers = descendants(proc.pid)
        assert len(workers) >= 2  # loky's worker processes (and its resource tracker)
        os.kill(proc.pid, sig)
        proc.wait()
        assert not wait_dead(workers), "worker processes outlived the Monte Carlo job"
    finally:
        kill_group(proc)


@pytest.fixture
def read_only(tmp_path):
    """A folder nobody can write in: mode 0o555, or for root (who ignores modes) a read-only tmpfs mount."""
    folder = tmp_path / "ro"
    folder.mkdir()
    if os.geteuid() != 0:
        folder.chmod(0o555)
        yield folder
        folder.chmod(0o755)
        return
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(folder)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(f"running as root and a read-only tmpfs cannot be mounted: {mounted.stderr.decode().strip()}")
    yield folder
    subprocess.run(["umount", str(folder)], check=True)


def one_line(err: str, prefix: str) -> bool:
    return err.count("\n") == 1 and err.endswith("\n") and err.startswith(prefix)


def test_an_unwritable_run_folder_is_one_line_and_exit_2(read_only, tmp_path):
    for run in (read_only, read_only / "run"):  # the folder itself, or a new one inside it
        out = flexlab(*SHORT, f"hydra.run.dir={run}", cwd=tmp_path)
        assert out.returncode == 2 and one_line(out.stderr, f"flexlab: cannot write the run folder {run}: "), out.stderr
    sweep = flexlab("-m", *SHORT, "controller.c1=4,5", f"hydra.sweep.dir={read_only / 'sweep'}", cwd=tmp_path)
    assert sweep.returncode == 2
    assert one_line(sweep.stderr, f"flexlab: cannot write the sweep folder {read_only / 'sweep'}: ")


def test_an_unwritable_publish_folder_stops_the_run_before_it_simulates(read_only, tmp_path):
    run = tmp_path / "run"
    out = flexlab(*SHORT, "run.publish=true", f"run.publish_dir={read_only / 'pub'}", f"hydra.run.dir={run}",
                  cwd=tmp_path)
    assert out.returncode == 2
    assert one_line(out.stderr, f"flexlab: cannot write the publish folder {read_only / 'pub'}: "), out.stderr
    assert not (run / runfiles.METRICS).exists()  # nothing was simulated


def test_a_config_the_job_composes_that_does_not_exist_is_one_line_and_leaves_no_folder(tmp_path):
    # The fair comparison composes its cases' experiments only once it runs: Hydra's own error, said once
    # (not after Hydra's "Error executing job" line), and the refused run's folder is gone.
    run = tmp_path / "fair"
    out = flexlab("+experiment=fair_comparison", "fair.cases=[{label: p, experiment: nosuch, budgets: [15.5]}]",
                  f"hydra.run.dir={run}", cwd=tmp_path)
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert out.stderr.startswith("flexlab: invalid configuration: +experiment=nosuch: no such experiment; the choices")
    assert not run.exists()
