"""Publishing is explicit (run.publish=true or python -m flexlab.publish), records the commit, refuses
uncommitted code (or marks it, with --allow-dirty) and unfinished results.  In a clean clone of the code."""

from __future__ import annotations

import pytest

from flexlab.runs import runfiles
from tests.support.clone import git, porcelain, run, snapshot_clone

SHORT = ["sim.T=2", "metrics.final_window_s=1"]


@pytest.fixture(scope="module")
def clone(tmp_path_factory):
    return snapshot_clone(tmp_path_factory.mktemp("publish") / "flexlab")


@pytest.fixture
def head(clone):
    yield git("rev-parse", "HEAD", cwd=clone).strip()
    git("checkout", "--quiet", "--", ".", cwd=clone)  # whatever a test changed or published
    git("clean", "-fdq", "--", "reports", cwd=clone)


@pytest.mark.slow
def test_publish_copies_a_finished_run_to_its_declared_folder(clone, head):
    folder = clone / "experiments" / "runs" / "check"
    made = run("-m", "flexlab", "+experiment=observer_check", "run.publish_dir=reports/observer_check",
               f"hydra.run.dir={folder}", cwd=clone)  # as experiments/regenerate_reports.sh, without run.publish
    assert made.returncode == 0, made.stderr
    assert porcelain(clone) == ""  # the run alone publishes nothing
    out = run("-m", "flexlab.publish", str(folder), cwd=clone)
    assert out.returncode == 0, out.stderr
    assert out.stdout == f"flexlab.publish: {folder} -> reports/observer_check\n"
    published = clone / "reports" / "observer_check"
    changed = set(porcelain(clone).splitlines())  # claims.json too, if its numbers differ from the committed
    # The report and the provenance change (the provenance is new where the committed folder has none).
    assert " M reports/observer_check/report.md" in changed
    assert changed & {" M reports/observer_check/provenance.json", "?? reports/observer_check/provenance.json"}
    assert all(line[3:].startswith("reports/observer_check/") for line in changed)
    report = (published / runfiles.REPORT).read_text().splitlines()
    assert report[2] == (f"> Made from commit `{head[:12]}` (no uncommitted changes). "
                         "Provenance: [provenance.json](provenance.json).")
    assert report[3:] == (folder / runfiles.REPORT).read_text().splitlines()[1:]
    assert (published / runfiles.CLAIMS).read_bytes() == (folder / runfiles.CLAIMS).read_bytes()
    record = runfiles.read_json(published / runfiles.PROVENANCE)
    assert record["git"] == {"commits": [head], "dirty": False} and record["published_from"] == folder.name
    assert record["source_provenance"] == runfiles.read_json(folder / runfiles.PROVENANCE)


@pytest.mark.slow
def test_run_publish_true_publishes_the_complete_run(clone, head, tmp_path):
    target = tmp_path / "pub"
    (target / runfiles.FIGURES).mkdir(parents=True)
    (target / runfiles.FIGURES / "figure_no_longer_made.png").write_bytes(b"old")
    folder = tmp_path / "run"
    out = run("-m", "flexlab", "+experiment=paper", *SHORT, "run.publish=true", f"run.publish_dir={target}",
              f"hydra.run.dir={folder}", cwd=clone)
    assert out.returncode == 0, out.stderr
    assert out.stdout.endswith(f"flexlab: published -> {target}\n")
    figures = sorted(p.name for p in (folder / runfiles.FIGURES).glob("*.png"))
    assert len(figures) == 7 and sorted(p.name for p in (target / runfiles.FIGURES).iterdir()) == figures
    assert (target / runfiles.CLAIMS).read_bytes() == (folder / runfiles.CLAIMS).read_bytes()
    record = runfiles.read_json(target / runfiles.PROVENANCE)
    assert record["source_provenance"]["complete"] is True and record["git"]["dirty"] is False


@pytest.mark.slow
def test_uncommitted_code_is_refused_or_marked(clone, head, tmp_path):
    (clone / "flexlab" / "metrics.py").write_text((clone / "flexlab" / "metrics.py").read_text() + "\n# edited\n")
    folder = tmp_path / "run"
    args = ["-m", "flexlab", "+experiment=paper", *SHORT, "run.figures=false", f"hydra.run.dir={folder}"]
    refused = run(*args, "run.publish=true", f"run.publish_dir={tmp_path / 'pub'}", cwd=clone)
    assert refused.returncode == 2
    assert refused.stderr.startswith("flexlab: run.publish=true refused: the source tree (1 changed: "
                                     "flexlab/metrics.py) is not a clean git commit")
    assert refused.stderr.count("\n") == 1 and not (folder / runfiles.METRICS).exists()  # before the simulation
    assert run(*args, cwd=clone).returncode == 0
    assert runfiles.read_json(folder / runfiles.PROVENANCE)["git"] == {"commit": head, "dirty": True,
                                                                       "changed": ["flexlab/metrics.py"], "untracked": []}
    out = run("-m", "flexlab.publish", str(folder), "--to", str(tmp_path / "pub"), cwd=clone)
    assert out.returncode == 2 and f"{folder} was made from uncommitted code" in out.stderr
    assert not (tmp_path / "pub").exists()
    out = run("-m", "flexlab.publish", str(folder), "--to", str(tmp_path / "pub"), "--allow-dirty", cwd=clone)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "pub" / runfiles.REPORT).read_text().splitlines()[2].startswith(
        f"> **Made with uncommitted changes** (on `{head[:12]}`)")
    assert runfiles.read_json(tmp_path / "pub" / runfiles.PROVENANCE)["git"]["dirty"] is True


def test_an_unfinished_result_is_refused(clone, head, tmp_path):
    folder = tmp_path / "killed"
    runfiles.write_json(folder / runfiles.METRICS, {"status": "ok"})
    out = run("-m", "flexlab.publish", str(folder), "--to", str(tmp_path / "pub"), cwd=clone)
    assert out.returncode == 2
    assert out.stderr == (f"flexlab.publish: {folder} holds no finished result "
                          f"(no {runfiles.PROVENANCE} or {runfiles.REPORT})\n")


@pytest.mark.slow
def test_a_sweep_publishes_its_report_when_asked(clone, head, tmp_path):
    sweep, target = tmp_path / "sweep", tmp_path / "ablation"
    out = run("-m", "flexlab", "-m", "+experiment=ablate_tau", "controller.tau3=1,3", "controller.tau4=2", *SHORT,
              "run.publish=true", f"hydra.callbacks.sweep_report.publish_dir={target}", f"hydra.sweep.dir={sweep}",
              cwd=clone)
    assert out.returncode == 0, out.stderr
    assert f"flexlab: published -> {target}" in out.stdout
    for name in (runfiles.SUMMARY_CSV, runfiles.SUMMARY_PARQUET):
        assert (target / name).read_bytes() == (sweep / name).read_bytes()
    assert sorted(p.name for p in (target / runfiles.FIGURES).iterdir()) == sorted(
        p.name for p in (sweep / runfiles.FIGURES).iterdir())
    assert runfiles.read_json(target / runfiles.PROVENANCE)["git"] == {"commits": [head], "dirty": False}
    assert porcelain(clone) == ""
