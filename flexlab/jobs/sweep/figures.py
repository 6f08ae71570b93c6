"""Plots of a sweep table: each metric against each swept parameter, and a heatmap for a 2-D grid.

Numeric parameters give lines (one per combination of the other swept
parameters), categorical ones points side by side.  Jobs without a value
(diverged, failed, error, incomplete, missing) are drawn as red crosses on the
axis, so a hole in a curve is never mistaken for a value.  Every axis says
what it measures and in which unit (:mod:`flexlab.jobs.sweep.labels`); values
spanning decades get a log axis; a far outlier does not flatten the rest: the
axis covers the other values and the outlier is a marker at the edge with its
value written beside it (:func:`value_axis`).  Legends sit below the panels.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from itertools import product
from typing import Callable

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from flexlab.jobs.sweep.aggregate import SweepTable, is_number  # noqa: E402
from flexlab.jobs.sweep.labels import key_label, metric_label  # noqa: E402
from flexlab.report.figures import plain_log_ticks  # noqa: E402

MAX_LINES = 8
FONT = 9  # [pt] the smallest text of the metric panels, readable with two panels a row at page width
LOG_SPAN = 30.0  # values (outliers aside) spanning this factor or more get a log axis
OUTLIER_IQR = 3.0  # an outlier lies this many interquartile ranges beyond the quartiles ...
CLIP_FACTOR = 3.0  # ... and is clipped only if showing it would stretch the axis by more than this factor


@dataclass(frozen=True)
class ValueAxis:
    """How a panel shows its values: log or linear, the range shown, which values lie outside it."""

    log: bool
    low: float | None  # None: matplotlib's own range (nothing clipped)
    high: float | None
    outliers: np.ndarray  # bool per value: drawn as an edge marker with its value

    def clipped(self, value: float) -> str | None:
        """'high' / 'low' for a value outside the range shown, else None."""
        if self.high is not None and value > self.high:
            return "high"
        if self.low is not None and value < self.low:
            return "low"
        return None


def value_axis(values) -> ValueAxis:
    """Scale and range for ``values`` (finite ones count; the others are marked elsewhere).

    Outliers are found on the log of the values when they are all positive (magnitudes), else on the
    values: beyond the quartiles by ``OUTLIER_IQR`` interquartile ranges.  The axis is logarithmic
    when the other values span ``LOG_SPAN`` or more; the outliers are left outside the range shown
    only if including them would stretch it by more than ``CLIP_FACTOR``.
    """
    v = np.asarray(values, float)
    finite = np.isfinite(v)
    none = np.zeros(v.shape, bool)
    if finite.sum() == 0:
        return ValueAxis(False, None, None, none)
    positive = bool((v[finite] > 0).all())
    space = np.where(finite, np.log10(np.where(finite & (v > 0), v, 1.0)), np.nan) if positive else v
    outliers = none.copy()
    if finite.sum() >= 4:
        q1, median, q3 = np.nanpercentile(space[finite], [25, 50, 75])
        spread = max(q3 - q1, 0.05 if positive else 0.05 * max(abs(median), 1e-300))
        with np.errstate(invalid="ignore"):
            outliers = finite & ((space > q3 + OUTLIER_IQR * spread) | (space < q1 - OUTLIER_IQR * spread))
    bulk = v[finite & ~outliers]
    log = positive and bulk.size > 0 and bulk.max() / bulk.min() >= LOG_SPAN
    if not outliers.any() or bulk.size == 0:
        return ValueAxis(log, None, None, none)
    shown = (np.log10(bulk) if log else bulk)
    everything = np.log10(v[finite]) if log else v[finite]
    width = float(shown.max() - shown.min())
    full = float(everything.max() - everything.min())
    if full <= CLIP_FACTOR * max(width, 1e-12 if not log else 0.05, abs(float(shown.mean())) * 1e-9):
        return ValueAxis(log, None, None, none)
    pad = 0.08 * (width if width > 0 else (0.5 if log else max(abs(float(shown.mean())), 1.0) * 0.1))
    low, high = float(shown.min()) - pad, float(shown.max()) + pad
    if log:
        low, high = 10 ** low, 10 ** high
    return ValueAxis(log, low, high, outliers)


def _is_numeric_param(values: pd.Series) -> bool:
    return all(is_number(v) for v in values.dropna()) and values.notna().any()


def _groups(frame: pd.DataFrame, others: list[str]):
    """(label, sub-frame) per combination of the other swept parameters."""
    if not others:
        yield "", frame
        return
    for key, sub in frame.groupby([frame[o].astype(str) for o in others], sort=True):
        key = key if isinstance(key, tuple) else (key,)
        yield ", ".join(f"{o}={k}" for o, k in zip(others, key)), sub


def _mark_missing(ax, xs) -> None:
    if len(xs):
        ax.plot(xs, np.zeros(len(xs)), "x", color="crimson", ms=8, mew=2, transform=ax.get_xaxis_transform(),
                clip_on=False, label="no completed run (diverged / failed / …)")


def _series(frame: pd.DataFrame, param: str, values: pd.Series, groups, numeric: bool, categories):
    """(label, x positions, values) per line or group of points of one panel."""
    out = []
    shown = groups[:MAX_LINES]
    width = 0.8 / max(1, len(shown))
    for g, (label, sub) in enumerate(shown):
        if numeric:
            order = sub.sort_values(param)
            out.append((label, order[param].to_numpy(float), values[order.index].to_numpy(float)))
        else:
            positions = {c: i for i, c in enumerate(categories)}
            xs = np.array([positions[str(v)] for v in sub[param]], float) + (g - (len(shown) - 1) / 2) * width
            out.append((label, xs, values[sub.index].to_numpy(float)))
    if numeric and len(groups) > MAX_LINES:  # too many combinations for lines: every job as a point
        out = [("", frame[param].to_numpy(float), values.to_numpy(float))]
    return out


def _draw_panel(ax, series, numeric: bool, many: bool) -> None:
    """Lines (numeric parameter) or points, on the value axis of all of them, outliers at its edge."""
    axis = value_axis(np.concatenate([y for _, _, y in series]) if series else [])
    if axis.log:
        ax.set_yscale("log")
        plain_log_ticks(ax.yaxis)
    for label, xs, ys in series:
        style = "o-" if numeric and not many else "o"
        line, = ax.plot(xs, ys, style, ms=4, label=label or None)
        for x, y in zip(xs, ys):
            side = axis.clipped(y) if np.isfinite(y) else None
            if side is None:
                continue
            edge = axis.high if side == "high" else axis.low
            ax.plot([x], [edge], "^" if side == "high" else "v", color=line.get_color(), ms=8, mec="black",
                    mew=0.6, clip_on=False, zorder=5, label="outside the range shown (value written beside it)")
            ax.annotate(f"{y:.3g}", (x, edge), xytext=(5, -9 if side == "high" else 3), textcoords="offset points",
                        fontsize=FONT, annotation_clip=False)
    if axis.low is not None:
        ax.set_ylim(axis.low, axis.high)


def metric_figure(table: SweepTable, param: str, metrics: list[str], units: dict[str, str] | None = None):
    """One panel per metric, against ``param``; ``units``: signal name -> unit
    (:func:`flexlab.jobs.sweep.labels.loop_units`)."""
    units = {} if units is None else units
    frame, others = table.frame, [p for p in table.swept if p != param]
    numeric = _is_numeric_param(frame[param])
    groups = list(_groups(frame, others))
    cols = min(2, len(metrics))  # two panels a row: a figure shown at page width keeps its text readable
    rows = math.ceil(len(metrics) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.6 * cols, 3.8 * rows), squeeze=False)
    categories = sorted(frame[param].astype(str).unique()) if not numeric else None
    for ax, metric in zip(axes.flat, metrics):
        # Only completed runs give values: a diverged run's partial maxima are not comparable.
        values = pd.to_numeric(frame[metric], errors="coerce").where(frame["status"] == "ok")
        series = _series(frame, param, values, groups, numeric, categories)
        _draw_panel(ax, series, numeric, many=numeric and len(groups) > MAX_LINES)
        for _, xs, ys in series:
            _mark_missing(ax, xs[~np.isfinite(ys)])
        if numeric and (frame[param] > 0).all() and frame[param].max() / frame[param].min() >= 20:
            ax.set_xscale("log")
            plain_log_ticks(ax.xaxis)
        if not numeric:
            ax.set_xticks(range(len(categories)), categories, rotation=20, ha="right", fontsize=FONT)
            ax.set_xlim(-0.6, len(categories) - 0.4)
        ax.set_xlabel(key_label(param, units), fontsize=FONT + 1)
        ax.set_ylabel(metric_label(metric, units), fontsize=FONT, wrap=True)
        ax.set_title(metric, fontsize=FONT + 1)
        ax.tick_params(which="both", labelsize=FONT)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(metrics):]:
        ax.set_visible(False)
    legend: dict = {}
    for ax in axes.flat:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            legend.setdefault(label, handle)
    labels, handles = list(legend), list(legend.values())
    fig.suptitle(f"metrics against {key_label(param, units)}", fontsize=FONT + 3)
    fig.tight_layout()
    if handles:  # below the panels, never over a curve
        rows_of_legend = math.ceil(len(handles) / 2)
        fig.subplots_adjust(bottom=min(0.4, (0.35 + 0.22 * rows_of_legend) / fig.get_figheight()
                                        + fig.subplotpars.bottom))
        fig.legend(handles, labels, loc="lower center", ncol=min(2, len(handles)), fontsize=FONT, frameon=False)
    return fig


def heatmap_figure(table: SweepTable, metric: str, units: dict[str, str] | None = None):
    """``metric`` over the 2-D grid of the two swept parameters; empty cells say why."""
    units = {} if units is None else units
    frame = table.frame
    px, py = table.swept
    xs = sorted(frame[px].unique(), key=_sort_key)
    ys = sorted(frame[py].unique(), key=_sort_key)
    grid = np.full((len(ys), len(xs)), np.nan)
    status = np.full(grid.shape, "", dtype=object)
    for _, r in frame.iterrows():
        i, j = ys.index(r[py]), xs.index(r[px])
        v = pd.to_numeric(pd.Series([r.get(metric)]), errors="coerce").iloc[0] if r["status"] == "ok" else np.nan
        grid[i, j], status[i, j] = v, r["status"]
    fig, ax = plt.subplots(figsize=(1.1 * len(xs) + 3, 0.8 * len(ys) + 2))
    finite = grid[np.isfinite(grid)]
    norm = None
    if finite.size and finite.min() > 0 and finite.max() / finite.min() > 30:
        norm = matplotlib.colors.LogNorm(finite.min(), finite.max())
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis_r", norm=norm)
    for i, j in product(range(len(ys)), range(len(xs))):
        text = f"{grid[i, j]:.3g}" if np.isfinite(grid[i, j]) else str(status[i, j])
        ax.text(j, i, text, ha="center", va="center", fontsize=8,
                color="crimson" if not np.isfinite(grid[i, j]) else "black",
                bbox={"facecolor": "white", "alpha": 0.6, "lw": 0, "pad": 1.5})
    long = max(len(str(x)) for x in xs) > 8
    ax.set_xticks(range(len(xs)), [str(x) for x in xs], rotation=20 if long else 0, ha="right" if long else "center")
    ax.set_yticks(range(len(ys)), [str(y) for y in ys])
    ax.set(xlabel=key_label(px, units), ylabel=key_label(py, units), title=f"{metric} over {px} × {py}")
    fig.colorbar(im, ax=ax, label=metric_label(metric, units))
    fig.tight_layout()
    return fig


def _sort_key(v):
    return (0, float(v), "") if is_number(v) else (1, 0.0, str(v))


def sweep_figures(table: SweepTable, metrics: list[str], primary: str,
                  units: dict[str, str] | None = None) -> dict[str, Callable[[], "plt.Figure"]]:
    """Every figure of the sweep report, by file name, each built when its entry is called (so that two
    processes can draw them, :func:`flexlab.report.figures.write_figures`); ``units``: signal name -> unit
    (:func:`flexlab.jobs.sweep.labels.loop_units`)."""
    builders = {f"metrics_vs_{_slug(p)}.png": functools.partial(metric_figure, table, p, metrics, units)
                for p in table.swept} if metrics else {}
    if len(table.swept) == 2 and primary in table.frame.columns:
        builders[f"heatmap_{primary}.png"] = functools.partial(heatmap_figure, table, primary, units)
    return builders


def _slug(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in name)
