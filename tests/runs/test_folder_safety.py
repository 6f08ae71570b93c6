"""Run folders are written only inside themselves: a planted link is refused (never followed), a folder in the
tracked source tree or a run.name that is a path is refused before anything is made, a folder's kind is its
own marker, a read-only run is re-rendered elsewhere, and a run leaves no empty log, stale lock or refused
folder behind."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from flexlab.runs import infolder, runfiles, runlock
from tests.support import ROOT

SHORT = ["+experiment=paper", "sim.T=2", "metrics.final_window_s=1"]
LINK_TAIL = ": flexlab writes a folder's files only in the folder itself, never through a link; remove the link\n"


def cli(module: str, *args: str, cwd: Path = ROOT, timeout: float = 180) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout)


def test_a_write_through_a_link_inside_a_locked_folder_is_refused(tmp_path):
    run, elsewhere = tmp_path / "run", tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "x.png").write_text("keep")
    with runlock.FolderLock(run):
        (run / "figures").symlink_to(elsewhere)
        with pytest.raises(infolder.LinkRefused, match="figures is a symbolic link"):
            runfiles.write_text(run / "figures" / "x.png", "overwritten")
        with pytest.raises(infolder.LinkRefused):
            infolder.remove(run / "figures" / "x.png")
        with pytest.raises(infolder.LinkRefused):
            runfiles.write_text(run / "figures" / "sub" / "y.png", "made through the link")
        runfiles.write_text(run / "a" / "b.txt", "inside")  # a real sub-folder is fine
    assert (elsewhere / "x.png").read_text() == "keep" and sorted(p.name for p in elsewhere.iterdir()) == ["x.png"]
    assert (run / "a" / "b.txt").read_text() == "inside"
    assert not (run / runlock.LOCK_NAME).exists()  # the lock file goes with the lock


def test_a_linked_lock_file_is_refused_and_its_target_not_truncated(tmp_path):
    run, precious = tmp_path / "run", tmp_path / "precious.txt"
    run.mkdir()
    precious.write_text("do not truncate me\n")
    (run / runlock.LOCK_NAME).symlink_to(precious)
    with pytest.raises(infolder.LinkRefused, match=r"\.flexlab\.lock is a symbolic link"):
        runlock.FolderLock(run).acquire()
    assert precious.read_text() == "do not truncate me\n"


def test_the_final_component_is_replaced_never_followed(tmp_path):
    run, precious = tmp_path / "run", tmp_path / "precious.txt"
    precious.write_text("keep\n")
    with runlock.FolderLock(run):
        (run / runfiles.REPORT).symlink_to(precious)
        runfiles.write_text(run / runfiles.REPORT, "# new report\n")
        assert not (run / runfiles.REPORT).is_symlink()
    assert precious.read_text() == "keep\n" and (run / runfiles.REPORT).read_text() == "# new report\n"


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("finished") / "run"
    out = cli("flexlab", *SHORT, f"hydra.run.dir={folder}")
    assert out.returncode == 0, out.stderr
    return folder


@pytest.fixture
def run_copy(finished_run, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(finished_run, copy, symlinks=True)
    return copy


@pytest.mark.slow
def test_a_finished_run_keeps_no_empty_log_nor_lock_and_names_its_kind(finished_run):
    names = sorted(p.name for p in finished_run.iterdir())
    assert runlock.LOCK_NAME not in names and not any(n.endswith(".log") for n in names), names
    record = runfiles.read_json(finished_run / runfiles.PROVENANCE)
    assert record[runfiles.KIND_KEY] == "simulate"
    assert sorted(record["manifest"]) == sorted(
        p.relative_to(finished_run).as_posix() for p in finished_run.rglob("*")
        if p.is_file() and ".hydra" not in p.parts and p.name != runfiles.PROVENANCE)


@pytest.mark.slow
def test_rerender_through_a_linked_figures_folder_is_one_line_and_writes_nothing_there(run_copy, tmp_path):
    elsewhere = tmp_path / "elsewhere"
    shutil.move(run_copy / runfiles.FIGURES, elsewhere)  # the run's own figures: its manifest still holds
    (run_copy / runfiles.FIGURES).symlink_to(elsewhere)
    before = {p.name: p.read_bytes() for p in elsewhere.iterdir()}
    out = cli("flexlab.rerender", str(run_copy))
    assert out.returncode == 2
    assert out.stderr == (f"flexlab.rerender: {run_copy / runfiles.FIGURES} is a symbolic link (to {elsewhere}) "
                          f"inside {run_copy}{LINK_TAIL}")
    assert {p.name: p.read_bytes() for p in elsewhere.iterdir()} == before


@pytest.mark.slow
def test_rerender_with_a_linked_lock_file_is_one_line_and_the_file_intact(run_copy, tmp_path):
    precious = tmp_path / "precious.txt"
    precious.write_text("not a pid\n")
    (run_copy / runlock.LOCK_NAME).symlink_to(precious)
    out = cli("flexlab.rerender", str(run_copy))
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "is a symbolic link" in out.stderr
    assert precious.read_text() == "not a pid\n"


@pytest.mark.slow
def test_a_numbered_sub_folder_leaves_a_run_a_run(run_copy):
    (run_copy / "0").mkdir()
    assert runfiles.folder_kind(run_copy) == runfiles.RUN
    report = (run_copy / runfiles.REPORT).read_text()
    out = cli("flexlab.rerender", str(run_copy))
    assert out.returncode == 0, out.stderr
    again = (run_copy / runfiles.REPORT).read_text()
    assert again.splitlines()[0] == report.splitlines()[0]  # the run's own report, not a sweep's
    assert "Re-rendered from this folder's files" in again and not (run_copy / runfiles.SUMMARY_CSV).exists()


@pytest.mark.slow
def test_a_file_missing_from_a_run_is_refused_by_load_and_publish(run_copy, tmp_path):
    import flexlab

    (run_copy / runfiles.METRICS).unlink()
    with pytest.raises(flexlab.LoadError):
        flexlab.load(run_copy)
    out = cli("flexlab.publish", str(run_copy), "--to", str(tmp_path / "X"), "--allow-dirty")
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and not (tmp_path / "X").exists()
    (run_copy / runfiles.METRICS).write_text("{}")  # put back, but not the run's
    out = cli("flexlab.publish", str(run_copy), "--to", str(tmp_path / "X"), "--allow-dirty")
    assert out.returncode == 2 and "metrics.json changed since the run recorded it" in out.stderr


@pytest.fixture
def read_only_run(run_copy):
    """The finished run on a read-only mount (root ignores modes), or mode 0o555 for a user."""
    if os.geteuid() != 0:
        for p in [run_copy, *run_copy.rglob("*")]:
            if p.is_dir():
                p.chmod(0o555)
        yield run_copy
        for p in [run_copy, *run_copy.rglob("*")]:
            if p.is_dir():
                p.chmod(0o755)
        return
    mounted = subprocess.run(["mount", "--bind", "-o", "ro", str(run_copy), str(run_copy)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(f"as root, a read-only bind mount is needed: {mounted.stderr.decode().strip()}")
    remounted = subprocess.run(["mount", "-o", "remount,bind,ro", str(run_copy)], capture_output=True)
    try:
        if remounted.returncode != 0:
            pytest.skip(f"the bind mount cannot be made read-only: {remounted.stderr.decode().strip()}")
        yield run_copy
    finally:
        subprocess.run(["umount", str(run_copy)], check=True)


@pytest.mark.slow
def test_a_read_only_run_is_one_line_offering_out_and_out_renders_a_complete_copy(read_only_run, tmp_path):
    import flexlab

    out = cli("flexlab.rerender", str(read_only_run))
    assert out.returncode == 2
    assert out.stderr.startswith(f"flexlab.rerender: cannot write {read_only_run}: ")
    assert out.stderr.endswith("; render it into another folder with --out DIR\n") and out.stderr.count("\n") == 1
    elsewhere = tmp_path / "elsewhere"
    out = cli("flexlab.rerender", str(read_only_run), "--out", str(elsewhere))
    assert out.returncode == 0, out.stderr
    assert "Re-rendered from this folder's files" in (elsewhere / runfiles.REPORT).read_text()
    assert flexlab.load(elsewhere).metrics == flexlab.load(read_only_run).metrics  # a complete, checked run folder
    assert runlock.LOCK_NAME not in {p.name for p in elsewhere.iterdir()}


@pytest.mark.slow
@pytest.mark.parametrize("override", ["hydra.run.dir=reports/paper", "hydra.run.dir=conf", "hydra.run.dir=.",
                                      "hydra.run.dir=flexlab/new_folder", "run.name=x/../../../../tmp/ESCAPED_T"])
def test_a_run_folder_in_the_source_tree_or_a_path_as_name_is_refused_before_anything_is_made(override, tmp_path):
    if not (ROOT / ".git").exists():
        pytest.skip("not a git checkout: there is no source tree to protect")
    before = subprocess.run(["git", "status", "--porcelain"], cwd=ROOT, capture_output=True, text=True).stdout
    out = cli("flexlab", *SHORT, override)
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    key = override.split("=")[0]
    assert out.stderr.startswith(f"flexlab: {override} is inside the source tree " if key == "hydra.run.dir"
                                 else "flexlab: invalid configuration: run.name = ")
    after = subprocess.run(["git", "status", "--porcelain"], cwd=ROOT, capture_output=True, text=True).stdout
    assert after == before  # no tracked file changed, no folder made in the tree
    assert not list((ROOT.parent / "tmp").glob("ESCAPED_T*"))  # where the default folder name would lead


@pytest.mark.slow
def test_a_rerender_into_the_source_tree_is_refused(run_copy):
    if not (ROOT / ".git").exists():
        pytest.skip("not a git checkout: there is no source tree to protect")
    before = subprocess.run(["git", "status", "--porcelain"], cwd=ROOT, capture_output=True, text=True).stdout
    for out_dir in ("DIR", "reports/paper"):  # a new folder beside the code, a tracked one
        out = cli("flexlab.rerender", str(run_copy), "--out", out_dir)
        assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
        assert out.stderr.startswith(f"flexlab.rerender: --out {out_dir} is inside the source tree ")
    after = subprocess.run(["git", "status", "--porcelain"], cwd=ROOT, capture_output=True, text=True).stdout
    assert after == before and not (ROOT / "DIR").exists()


@pytest.mark.slow
def test_a_sweep_folder_in_the_source_tree_is_refused(tmp_path):
    if not (ROOT / ".git").exists():
        pytest.skip("not a git checkout: there is no source tree to protect")
    out = cli("flexlab", "-m", *SHORT, "controller.c1=3.5,4.5", "hydra.sweep.dir=conf/sweep")
    assert out.returncode == 2 and out.stderr.startswith("flexlab: hydra.sweep.dir=conf/sweep is inside the source")
    assert not (ROOT / "conf" / "sweep").exists()


@pytest.mark.slow
def test_a_refused_run_leaves_no_folder_it_made(tmp_path):
    folder = tmp_path / "refused"
    out = cli("flexlab", *SHORT, "controller.c1=-1", f"hydra.run.dir={folder}")
    assert out.returncode == 2 and out.stderr.startswith("flexlab: invalid configuration: controller.c1")
    assert not folder.exists()
    kept = tmp_path / "mine"
    (kept / "notes.txt").parent.mkdir()
    (kept / "notes.txt").write_text("mine")
    out = cli("flexlab", *SHORT, "controller.c1=-1", f"hydra.run.dir={kept}")
    assert out.returncode == 2 and (kept / "notes.txt").read_text() == "mine"  # a folder it did not make stays
    assert runlock.LOCK_NAME not in {p.name for p in kept.iterdir()}


@pytest.mark.slow
def test_a_sweep_report_finds_jobs_wherever_the_subdir_puts_them(tmp_path):
    sweep = tmp_path / "sweep"
    out = cli("flexlab", "-m", *SHORT, "controller.c1=3.5,4.5", "hydra.sweep.subdir=${hydra.job.override_dirname}",
              f"hydra.sweep.dir={sweep}", timeout=400)
    assert out.returncode == 0, out.stderr
    jobs = runfiles.SweepFolder(sweep).jobs()
    assert sorted(jobs) == [0, 1] and all("controller.c1=" in job.root.name for job in jobs.values())
    for job in jobs.values():  # tidy: no stale lock, no empty log
        names = {p.name for p in job.root.iterdir()}
        assert runlock.LOCK_NAME not in names and not any(n.endswith(".log") for n in names), names
    report = (sweep / runfiles.REPORT).read_text()
    assert "missing" not in report and "| 0 | 3.5 | ok |" in report and "| 1 | 4.5 | ok |" in report


def test_a_folder_kind_is_its_marker_not_its_shape(tmp_path):
    run = tmp_path / "run"
    runfiles.write_json(run / runfiles.PROVENANCE, {runfiles.KIND_KEY: "simulate", "complete": True})
    (run / "0").mkdir()
    runfiles.write_json(run / "0" / runfiles.PROVENANCE, {runfiles.KIND_KEY: "simulate"})  # even a job-like one
    assert runfiles.folder_kind(run) == runfiles.RUN
    runfiles.write_json(run / runfiles.PROVENANCE, {runfiles.KIND_KEY: "tune"})
    assert runfiles.folder_kind(run) == "tune"  # a kind rerender does not draw, named as such
    (run / runfiles.MULTIRUN).write_text("hydra: {}\n")
    assert runfiles.folder_kind(run) == runfiles.SWEEP  # Hydra's own marker of a sweep


def test_a_folder_is_in_the_source_tree_unless_git_ignores_it(tmp_path):
    from flexlab.runs.runguard import in_source_tree

    repo = tmp_path / "repo"
    (repo / "conf").mkdir(parents=True)
    (repo / "conf" / "config.yaml").write_text("a: 1\n")
    (repo / ".gitignore").write_text("/experiments/*\n")
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    subprocess.run(["git", "-C", str(repo), "add", "."], check=True)
    assert in_source_tree(repo / "conf", root=repo) and in_source_tree(repo, root=repo)
    assert in_source_tree(repo / "reports" / "paper", root=repo)  # not there yet, and not ignored
    assert not in_source_tree(repo / "experiments" / "runs" / "x", root=repo)
    assert not in_source_tree(tmp_path / "elsewhere", root=repo)
    (tmp_path / "link").symlink_to(repo / "conf")
    assert in_source_tree(tmp_path / "link", root=repo)  # reached through a link: still the tree


def test_a_sweep_job_folder_that_is_a_link_is_skipped_not_written(tmp_path, capsys):
    from flexlab.runs import jobstate

    elsewhere, sweep = tmp_path / "elsewhere", tmp_path / "sweep"
    elsewhere.mkdir()
    sweep.mkdir()
    (sweep / "0").symlink_to(elsewhere)
    with jobstate.claimed(sweep / "0") as ours:
        assert ours is False
    assert list(elsewhere.iterdir()) == [] and "is a symbolic link" in capsys.readouterr().err
