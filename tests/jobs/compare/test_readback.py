"""A comparison's variants are complete run folders: loaded, listed and re-rendered like runs."""

from __future__ import annotations

import csv
import io

import pytest

import flexlab
from flexlab.jobs import rerender
from flexlab.runs import runfiles
from tests.support.results import small_comparison

pytestmark = pytest.mark.slow  # a comparison job in a subprocess


@pytest.fixture(scope="module")
def comparison(tmp_path_factory):
    return small_comparison(tmp_path_factory.mktemp("comparison") / "run")


def test_every_variant_loads_as_the_run_the_comparison_measured(comparison):
    summary = runfiles.read_json(comparison / runfiles.COMPARISON)
    for label, metrics in summary["metrics"].items():
        outcome = flexlab.load(comparison / "variants" / label)
        assert outcome.metrics["max_abs_s1_final"] == metrics["max_abs_s1_final"]
        (variant,) = [v for v in outcome.cfg.comparison.variants if v.label == label]
        assert outcome.overrides[-len(variant.overrides):] == list(variant.overrides)
    eso = runfiles.read_json(runfiles.RunFolder(comparison / "variants" / "eso").provenance)
    assert eso["complete"] is True and eso["overrides"][-1] == "controller=eso"


def test_rerendering_a_comparison_rewrites_its_report_from_the_files(comparison):
    before = (comparison / runfiles.REPORT).read_text()
    assert rerender.main([str(comparison)]) == 0
    after = (comparison / runfiles.REPORT).read_text()
    title, _, rest = after.partition("\n")
    assert title == before.partition("\n")[0]
    assert rest.startswith(f"\n> {rerender.RERENDERED}\n")
    assert rest.removeprefix(f"\n> {rerender.RERENDERED}\n") == before.partition("\n")[2]
    assert (comparison / "variants" / "eso" / runfiles.FIGURES / "control_input.png").exists()  # drawn now


def test_rerendering_a_comparison_refuses_the_options_of_sweeps(comparison, capsys):
    assert rerender.main([str(comparison), "--primary", "max_abs_u"]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_the_listing_and_the_comparison_of_runs_take_the_variants(comparison, tmp_path, capsys):
    from flexlab.report import runs_compared
    from flexlab.runs import listing

    assert listing.main([str(comparison), "--csv"]) == 0
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    labels = list(runfiles.read_json(comparison / runfiles.COMPARISON)["metrics"])
    assert [r["folder"] for r in rows] == ["run", *(f"run/variants/{label}" for label in labels)]
    assert [r["kind"] for r in rows] == ["comparison", *["variant"] * len(labels)]
    assert all(r["status"] == "ok" for r in rows)
    out = tmp_path / "cmp"
    assert runs_compared.main([str(comparison / "variants" / "eso"), str(comparison / "variants" / "nn_dsc"),
                               "--out", str(out)]) == 0
    assert "| controller.name | eso | nn_dsc |" in (out / runfiles.REPORT).read_text()
