"""Finished runs side by side: ``python -m flexlab.compare RUN_A RUN_B [...] [--out FOLDER]``.

Read from the runs' files alone (``config.yaml``, ``metrics.json``, ``claims.json``,
``timeseries.parquet``): the config keys whose values differ (runs of different plants are allowed; the
report then names the plant keys that differ), every metric and every verdict side by side, and two
figures overlaying the runs: the tracking error s1 = y − yr and the applied input u.  The folder written
(``--out``, default a new ``experiments/runs/<date>_<time>_compare_<pid>-<id>/``) holds ``report.md`` and
``figures/``.  Fewer than two folders, a folder that is not a run, or an ``--out`` folder already holding
files is one line and exit status 2, before anything is written.
"""

from __future__ import annotations

import argparse
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from flexlab.report.markdown import table  # noqa: E402
from flexlab.runs import runfiles  # noqa: E402
from flexlab.runs.naming import new_run_folder  # noqa: E402

ABSENT = "(absent)"  # a key one run's config has and another's lacks
_OUTPUT = re.compile(r"y(_\d+)?")  # y, or y_1, y_2 on an arm (flexlab.sim.closed_loop names them so)


class Refused(ValueError):
    """Bad input: the message is the one line printed."""


@dataclass
class RunFiles:
    """One run as the comparison reads it."""

    folder: Path
    label: str
    config: dict[str, Any]  # flattened: dotted key -> value
    metrics: dict[str, Any]
    verdicts: dict[str, str]
    frame: pd.DataFrame


def flatten(tree: Any, prefix: str = "") -> dict[str, Any]:
    """A nested config as {dotted key: leaf value}; a list is one leaf."""
    if isinstance(tree, dict):
        out: dict[str, Any] = {}
        for key, value in tree.items():
            out.update(flatten(value, f"{prefix}{key}."))
        return out
    return {prefix[:-1]: tree}


def read_run(folder: Path, label: str) -> RunFiles:
    """The run in ``folder``; :class:`Refused` naming the folder if it is not a finished run's."""
    folder = Path(folder)
    if not folder.is_dir():
        raise Refused(f"no such folder: {folder}")
    kind = runfiles.folder_kind(folder)
    if kind != runfiles.RUN:
        hint = (" (a comparison: give its variants, variants/<label>)" if kind == runfiles.COMPARISON_JOB else
                " (a sweep: give its jobs, 0/, 1/, ...)" if kind == runfiles.SWEEP else "")
        raise Refused(f"{folder} is not a run folder (config.yaml, timeseries.parquet){hint}")
    files = runfiles.RunFolder(folder)
    if not files.metrics.exists():
        raise Refused(f"{folder}: no {runfiles.METRICS}: the run did not finish")
    claims = runfiles.read_json(files.claims) if files.claims.exists() else []
    return RunFiles(folder, label, flatten(runfiles.read_yaml(files.config)), runfiles.read_json(files.metrics),
                    {str(c["id"]): str(c["verdict"]) for c in claims}, pd.read_parquet(files.timeseries))


def labels(folders: list[Path]) -> list[str]:
    """Each run's folder name; the parent's too where names repeat (two sweeps' job 0)."""
    names = [Path(f).resolve().name for f in folders]
    if len(set(names)) == len(names):
        return names
    return [f"{Path(f).resolve().parent.name}/{Path(f).resolve().name}" for f in folders]


def differing(runs: list[RunFiles]) -> list[str]:
    """The config keys whose values are not the same in every run (``run.*`` aside: names, not results)."""
    keys = sorted({k for r in runs for k in r.config if not k.startswith("run.")})
    sections = {k.rpartition(".")[0] for k in keys}  # a section null in one run: its keys say how they differ
    return [k for k in keys if k not in sections and len({repr(r.config.get(k, ABSENT)) for r in runs}) > 1]


def _pairs(frame: pd.DataFrame, first: str) -> list[tuple[str, str]]:
    """(output, reference) columns: y/yr, or y_1/yr_1, ... on an arm; (input, input) for u, u_1, ..."""
    if first == "y":
        return [(c, f"yr{c[1:]}") for c in frame.columns if _OUTPUT.fullmatch(c) and f"yr{c[1:]}" in frame.columns]
    return [(c, c) for c in frame.columns if f"{c}_cmd" in frame.columns]


def overlay(runs: list[RunFiles], what: str):
    """Every run's tracking error s1 = y − yr (``what="s1"``, with |s1| on a log axis below) or its applied
    input u (``what="u"``, alone)."""
    tracking = what == "s1"
    fig, axes = plt.subplots(2 if tracking else 1, 1, figsize=(8, 5.6 if tracking else 3.6), squeeze=False)
    for run in runs:
        pairs = _pairs(run.frame, "y" if tracking else "u")
        t = run.frame["t"].to_numpy()
        for signal, reference in pairs:
            v = run.frame[signal].to_numpy() - (run.frame[reference].to_numpy() if tracking else 0.0)
            shown = run.label if len(pairs) == 1 else f"{run.label} {signal}"
            axes[0, 0].plot(t, v, lw=1.3, label=shown)
            if tracking:
                axes[1, 0].plot(t, np.maximum(np.abs(v), 1e-300), lw=1.3, label=shown)
    axes[0, 0].set(ylabel="s1 = y − yr [rad]" if tracking else "u [N m]",
                   title="Tracking error, runs compared" if tracking else "Applied input, runs compared")
    if tracking:
        axes[1, 0].set(ylabel="|s1| [rad] (log)", yscale="log")
    axes[-1, 0].set(xlabel="time t [s]")
    for ax in axes[:, 0]:
        ax.grid(alpha=0.3, which="both")
        ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig


def _value(value: Any) -> Any:
    if isinstance(value, list):
        return " ".join(map(str, value)) if value else "[]"
    return value


def markdown(runs: list[RunFiles], figure_names: list[str]) -> str:
    """The comparison report: the runs, the config keys that differ, metrics, verdicts, figures."""
    names = [r.label for r in runs]
    keys = differing(runs)
    plant_keys = [k for k in keys if k.startswith("plant.")]
    lines = ["# flexlab: runs compared", "", table(["run", "folder"], [(r.label, str(r.folder)) for r in runs]), ""]
    if plant_keys:
        lines += [f"**The runs are of different plants**: {', '.join(f'`{k}`' for k in plant_keys)} differ; "
                  "their numbers are of different systems.", ""]
    lines += ["## Configuration differences", ""]
    lines += [table(["key", *names], [(k, *(_value(r.config.get(k, ABSENT)) for r in runs)) for k in keys])
              if keys else "None: the runs have the same configuration (the `run` section aside)."]
    metric_keys = list(dict.fromkeys(k for r in runs for k in r.metrics))
    lines += ["", "## Metrics", "", table(["metric", *names], [(k, *(r.metrics.get(k) for r in runs))
                                                                for k in metric_keys])]
    claim_ids = list(dict.fromkeys(c for r in runs for c in r.verdicts))
    lines += ["", "## Verdicts", ""]
    lines += [table(["claim", *names], [(c, *(r.verdicts.get(c, "—") for r in runs)) for c in claim_ids])
              if claim_ids else "No run judged a claim."]
    lines += ["", "## Figures", ""] + [f"![{n}](figures/{n})" for n in figure_names]
    return "\n".join(lines) + "\n"


def compare(folders: list[Path], out: Path) -> Path:
    """Write the comparison of the runs in ``folders`` into ``out``; its report."""
    if len(folders) < 2:
        raise Refused(f"give at least two run folders to compare (got {len(folders)})")
    runs = [read_run(f, label) for f, label in zip(folders, labels(folders))]
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise Refused(f"--out {out} already holds files; choose a new folder")
    try:
        runfiles.check_writable(out)
    except OSError as err:
        raise Refused(f"cannot write {out}: {err.strerror or err}") from None
    names = []
    for name, what in (("tracking_error.png", "s1"), ("control_input.png", "u")):
        fig = overlay(runs, what)
        runfiles.write_figure(out / runfiles.FIGURES / name, fig)
        plt.close(fig)
        names.append(name)
    return runfiles.write_text(out / runfiles.REPORT, markdown(runs, names))


def main(argv: list[str] | None = None) -> int:
    """``python -m flexlab.compare RUN_A RUN_B [...] [--out FOLDER]``; the exit status (2: refused)."""
    parser = argparse.ArgumentParser(prog="python -m flexlab.compare", description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path, nargs="+", help="two or more run folders (a comparison's variants too)")
    parser.add_argument("--out", type=Path, default=None, help="the folder to write (default: a new one under "
                                                               "experiments/runs/)")
    args = parser.parse_args(argv)
    try:
        report = compare(args.runs, args.out or new_run_folder("compare"))
    except Refused as err:
        print(f"flexlab.compare: {err}", file=sys.stderr)
        return 2
    print(f"flexlab.compare: {report}")
    return 0
