"""Publishing swaps the whole report set in at once: a publisher killed at any point leaves the complete old
set or the complete new one; two publishers of one target never mix; a result is published only if its
files are those its provenance's manifest lists; a link in the target is refused, never followed."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from flexlab.runs import jobstate, provenance, publish, runfiles, testhook
from tests.support.processes import kill_group, wait_paused


def finished_result(folder: Path, version: str) -> Path:
    """A finished result folder (as a job leaves it): report, claims, figures, provenance with its manifest."""
    runfiles.write_text(folder / runfiles.REPORT, f"# Result {version}\n\nbody {version}\n")
    runfiles.write_json(folder / runfiles.CLAIMS, [{"id": "P1", "version": version}])
    for name in ("a.png", f"only_{version}.png"):
        runfiles.write_text(folder / runfiles.FIGURES / name, f"png {version} {name}")
    jobstate.record_provenance(folder, None, complete=True, status="ok", wall_time_s=0.0, kind="simulate")
    return folder


def digests(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` (hidden ones too) and its sha256."""
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def publish_cli(*args: str, env: dict | None = None, **popen):
    return subprocess.Popen([sys.executable, "-m", "flexlab.publish", *args, "--allow-dirty"],
                            env={**os.environ, **(env or {})}, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, **popen)


def complete_set(target: Path) -> bool:
    """Does ``target`` hold exactly the files its provenance lists, each with its recorded sha256?"""
    record = runfiles.read_json(target / runfiles.PROVENANCE)
    files = {k: v for k, v in digests(target).items() if k != runfiles.PROVENANCE}
    return provenance.manifest_mismatch(target, record) is None and set(files) == set(record[provenance.MANIFEST])


STAGES = ["writing:report.md", "wrote:report.md", "wrote:claims.json", "wrote:a.png", "wrote:only_new.png",
          "writing:provenance.json", "wrote:provenance.json", "publish:staged", "publish:swapped"]


@pytest.mark.slow
@pytest.mark.parametrize("stage", STAGES)
def test_a_publisher_killed_anywhere_leaves_the_old_or_the_new_set_whole(tmp_path, stage):
    old, new, target = finished_result(tmp_path / "old", "old"), finished_result(tmp_path / "new", "new"), tmp_path / "X"
    assert publish.publish(old, target, allow_dirty=True) == target
    before = digests(target)
    announce = tmp_path / "paused"
    proc = publish_cli(str(new), "--to", str(target), env={testhook.STAGE: stage, testhook.ANNOUNCE: str(announce)})
    try:
        wait_paused(proc, announce, timeout=60)
    finally:
        kill_group(proc)
    after = digests(target)
    swapped = stage == "publish:swapped"
    assert complete_set(target)
    if swapped:
        assert "figures/only_new.png" in after and "figures/only_old.png" not in after
        assert runfiles.read_json(target / runfiles.PROVENANCE)["published_from"] == new.name
    else:
        assert after == before  # not one file of the old set touched
    # The next publisher clears what the killed one left beside the target, and publishes whole.
    assert publish.publish(new, target, allow_dirty=True) == target
    assert complete_set(target) and "figures/only_old.png" not in digests(target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["X", "new", "old", "paused"]


@pytest.mark.slow
def test_two_publishers_of_one_target_one_wins_the_other_is_refused(tmp_path):
    old, new, target = finished_result(tmp_path / "old", "old"), finished_result(tmp_path / "new", "new"), tmp_path / "X"
    announce = tmp_path / "paused"
    first = publish_cli(str(new), "--to", str(target),
                        env={testhook.STAGE: "wrote:claims.json", testhook.ANNOUNCE: str(announce)})
    try:
        wait_paused(first, announce, timeout=60)
        second = subprocess.run([sys.executable, "-m", "flexlab.publish", str(old), "--to", str(target),
                                 "--allow-dirty"], capture_output=True, text=True, timeout=60)
        assert second.returncode == 2
        assert second.stderr == (f"flexlab.publish: {target} is being published by another process "
                                 f"(pid {first.pid}); try again when it is done\n")
        assert not target.exists()  # the first one's set is not in place yet, and the second added nothing
    finally:
        kill_group(first)
    assert publish.publish(old, target, allow_dirty=True) == target and complete_set(target)
    assert runfiles.read_json(target / runfiles.PROVENANCE)["published_from"] == old.name


def test_a_result_missing_or_changing_a_file_is_refused(tmp_path):
    target = tmp_path / "X"
    gone = finished_result(tmp_path / "gone", "x")
    (gone / runfiles.CLAIMS).unlink()
    with pytest.raises(publish.PublishError, match=r"claims\.json is missing \(listed in its provenance\.json\)"):
        publish.publish(gone, target, allow_dirty=True)
    edited = finished_result(tmp_path / "edited", "x")
    (edited / runfiles.FIGURES / "a.png").write_text("another figure")
    with pytest.raises(publish.PublishError, match=r"figures/a\.png changed since the run recorded it"):
        publish.publish(edited, target, allow_dirty=True)
    added = finished_result(tmp_path / "added", "x")
    (added / runfiles.FIGURES / "planted.png").write_text("not the run's")
    with pytest.raises(publish.PublishError, match=r"figures/planted\.png not in the manifest"):
        publish.publish(added, target, allow_dirty=True)
    assert not target.exists()


def test_a_link_in_the_target_is_refused_and_what_it_points_to_kept(tmp_path):
    result, target, elsewhere = finished_result(tmp_path / "r", "new"), tmp_path / "X", tmp_path / "DIR"
    elsewhere.mkdir()
    (elsewhere / "precious.png").write_text("keep me")
    target.mkdir()
    (target / runfiles.FIGURES).symlink_to(elsewhere)
    out = subprocess.run([sys.executable, "-m", "flexlab.publish", str(result), "--to", str(target), "--allow-dirty"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert out.stderr == (f"flexlab.publish: {target / runfiles.FIGURES} is a symbolic link (to {elsewhere}) inside "
                          f"{target}: flexlab writes a folder's files only in the folder itself, never through a "
                          "link; remove the link\n")
    assert [p.name for p in elsewhere.iterdir()] == ["precious.png"] and (target / runfiles.FIGURES).is_symlink()
    assert sorted(p.name for p in target.iterdir()) == [runfiles.FIGURES]


def test_files_publishing_does_not_manage_are_kept(tmp_path):
    target = tmp_path / "X"
    publish.publish(finished_result(tmp_path / "old", "old"), target, allow_dirty=True)
    (target / "README.txt").write_text("written by hand")
    publish.publish(finished_result(tmp_path / "new", "new"), target, allow_dirty=True)
    assert (target / "README.txt").read_text() == "written by hand"
    assert sorted(digests(target)) == ["README.txt", runfiles.CLAIMS, "figures/a.png", "figures/only_new.png",
                                       runfiles.PROVENANCE, runfiles.REPORT]


def test_without_an_atomic_exchange_a_swap_cut_short_is_put_back(tmp_path, monkeypatch):
    old, new, target = finished_result(tmp_path / "old", "old"), finished_result(tmp_path / "new", "new"), tmp_path / "X"
    publish.publish(old, target, allow_dirty=True)
    before = digests(target)
    monkeypatch.setattr(publish, "_exchange", lambda a, b: False)  # a system without renameat2's exchange
    aside = tmp_path / f".X{publish.ASIDE}"
    os.rename(target, aside)  # the first rename of swap_in, then killed
    publish._remove_leftovers(target)  # what the next publisher does first
    assert digests(target) == before and not aside.exists()
    publish.publish(new, target, allow_dirty=True)
    assert complete_set(target) and runfiles.read_json(target / runfiles.PROVENANCE)["published_from"] == new.name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["X", "new", "old"]
