"""A finished comparison read back from its folder: each variant loaded as a run, the rest from ``comparison.json``.

The variants are read (and checked) by :func:`flexlab.jobs.run.readback.load`; the law sizes, the
robustness grid, the claims and the timings are what ``comparison.json`` recorded (they are not recomputed:
the grid alone is many simulations).  :func:`variant_folders` finds the variant run folders of a
comparison or of a comparison in several scenarios (``scenarios/<name>/variants/<label>/``).
"""

from __future__ import annotations

from pathlib import Path

from flexlab.analysis.complexity import StepSize
from flexlab.claims import Claim
from flexlab.jobs.compare.comparison import Comparison
from flexlab.jobs.run.readback import LoadError, load
from flexlab.runs import runfiles

SCENARIOS = "scenarios"


def is_per_scenario(folder: Path) -> bool:
    """Is ``folder`` a comparison run once per scenario (its comparisons under ``scenarios/``)?"""
    return "scenarios" in runfiles.read_json(runfiles.ComparisonFolder(Path(folder)).summary)


def comparison_folders(folder: Path) -> list[Path]:
    """The plain comparison folders of ``folder``: itself, or one per scenario."""
    folder = Path(folder)
    if not is_per_scenario(folder):
        return [folder]
    return sorted(p for p in (folder / SCENARIOS).iterdir() if runfiles.ComparisonFolder(p).summary.exists())


def variant_folders(folder: Path) -> list[Path]:
    """Every variant run folder of the comparison in ``folder``, in the order the comparison ran them."""
    found = []
    for comparison in comparison_folders(folder):
        labels = runfiles.read_json(runfiles.ComparisonFolder(comparison).summary)["metrics"]
        found += [runfiles.ComparisonFolder(comparison).variant(label).root for label in labels]
    return found


def load_comparison(folder: Path) -> Comparison:
    """The plain comparison in ``folder`` (not one per scenario), its variants loaded and checked."""
    files = runfiles.ComparisonFolder(Path(folder))
    data = runfiles.read_json(files.summary)
    if "metrics" not in data:
        raise LoadError(f"{files.summary} holds no variants' metrics (a comparison per scenario? "
                        f"read {Path(folder) / SCENARIOS}/<name>)")
    outcomes = {label: load(files.variant(label).root) for label in data["metrics"]}
    settings = next(iter(outcomes.values())).cfg.comparison
    if settings is None or [v.label for v in settings.variants] != list(outcomes):
        raise LoadError(f"{files.summary}: its variants {list(outcomes)} are not the comparison.variants "
                        "their configs name")
    sizes = {label: [StepSize(**s) for s in steps] for label, steps in data["law_sizes"].items()}
    return Comparison(settings, outcomes, sizes, data["robustness"], [Claim.from_dict(c) for c in data["claims"]],
                      data.get("timings_s") or {})
