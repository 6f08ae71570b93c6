"""The paper's Figs. 2–7 from a SimResult, plus the control input — for whatever loop ran.

Figs. 2–5: each estimated state with its estimate (top) and |estimation
error| on a log scale (bottom: the errors span decades, down to 1e-6 and
below); Fig. 6: y against yr; Fig. 7: the tracking error s1 = y - yr; then
the control input.  Which states, estimates, outputs and inputs exist, with
their units, comes from the loop's :class:`~flexlab.sim.closed_loop.LoopLayout`:
the ESO's estimates get the same figures, a state-feedback loop one figure
of its plant states instead.
"""

from __future__ import annotations

import functools
import multiprocessing
import os
from pathlib import Path
from typing import Callable

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import LogFormatter  # noqa: E402

from flexlab.runs import infolder, lifeline, runfiles  # noqa: E402
from flexlab.sim.result import SimResult  # noqa: E402

TINY = 1e-300  # |error| floor on a log axis (an exact zero has no logarithm)


def plain_log_ticks(axis) -> None:
    """Label a log axis in plain text (1e-06, 0.01) rather than mathtext ($10^{-6}$).

    Why: parsing mathtext tick labels was most of what a run's seven figures cost.
    matplotlib's own LogFormatter decides which ticks get a label, as on any log axis.
    """
    axis.set_major_formatter(LogFormatter())
    axis.set_minor_formatter(LogFormatter())


def _finish(ax, result: SimResult, legend: bool = True) -> None:
    """Mark where a diverged/failed run stopped, and show only the time it was simulated (the grid up to the
    stop, not the empty rest of the horizon); grid and legend (placed where it covers least)."""
    if result.status.value != "ok" and result.t_stop is not None:
        ax.axvline(result.t_stop, color="crimson", ls=":", lw=1.2,
                   label=f"{result.status.value} at {result.t_stop:.3g} s ({len(result.t)} output samples)")
        start = float(result.t[0]) if len(result.t) else 0.0
        ax.set_xlim(start, start + 1.05 * max(result.t_stop - start, 1e-9))
    ax.grid(alpha=0.3, which="both")
    if legend:
        ax.legend(loc="best", fontsize=8)


def estimate_figure(result: SimResult, pair, number: int | None):
    """One estimated quantity with its estimate (top) and |true − estimate| on a log axis (bottom)."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.5, 5.2), sharex=True)
    unit = f" [{pair.unit}]" if pair.unit else ""
    top.plot(result.t, result.signals[pair.true], lw=1.6, marker=_marker(result), label=f"{pair.true} (true)")
    top.plot(result.t, result.signals[pair.estimate], "--", lw=1.4, marker=_marker(result),
             label=f"{pair.estimate} (estimate)")
    top.set_ylabel(f"{pair.true}, {pair.estimate}{unit}")
    prefix = f"Fig. {number}: " if number is not None else ""
    top.set_title(f"{prefix}{pair.label or pair.true} and its estimate")
    error = np.abs(result.signals[pair.error])
    bottom.semilogy(result.t, np.maximum(error, TINY), color="tab:red", lw=1.2,
                    label=f"|{pair.error}| = |{pair.true} − {pair.estimate}|")
    plain_log_ticks(bottom.yaxis)
    finite = error[np.isfinite(error) & (error > 0)]
    if finite.size:
        bottom.set_ylim(max(finite.min(), finite.max() * 1e-12) / 2, finite.max() * 2)
    bottom.set_ylabel(f"|estimation error|{unit}")
    bottom.set_xlabel("time t [s]")
    for ax in (top, bottom):
        _finish(ax, result)
    fig.tight_layout()
    return fig


def plant_states_figure(result: SimResult, layout):
    """Every plant state over time (a loop without an estimator has nothing to compare them with)."""
    states = layout.plant_states
    fig, axes = plt.subplots(len(states), 1, figsize=(7.5, 1.6 * len(states) + 1), sharex=True, squeeze=False)
    for ax, s in zip(axes[:, 0], states):
        ax.plot(result.t, result.signals[s.name], lw=1.3, label=s.name)
        ax.set_ylabel(s.axis(), fontsize=8)
        _finish(ax, result)
    axes[0, 0].set_title("Plant states (state feedback: no estimates)")
    axes[-1, 0].set_xlabel("time t [s]")
    fig.tight_layout()
    return fig


def _marker(result: SimResult) -> str | None:
    """Dots on the output samples of a run with few of them (one that stopped early), so none is hidden."""
    return "." if len(result.t) < 100 else None


def tracking_figure(result: SimResult, layout):
    """Fig. 6: every output y against its reference yr; on an arm each joint's pair in its own colour."""
    fig, ax = plt.subplots(figsize=(7.5, 3.4))
    single = len(layout.outputs) == 1
    for i, (y, r) in enumerate(zip(layout.outputs, layout.references)):
        colour = f"C{i}"
        ax.plot(result.t, result.signals[r], ls="--", color="k" if single else colour, lw=1.2, alpha=0.9,
                label=f"{r} (reference)")
        ax.plot(result.t, result.signals[y], color=colour, lw=1.6, alpha=0.8 if not single else 1.0,
                marker=_marker(result), label=f"{y} (output)")
    unit = layout.output_signals[0].unit
    ax.set(xlabel="time t [s]", ylabel=f"output [{unit}]", title="Fig. 6: tracking of the reference")
    _finish(ax, result)
    fig.tight_layout()
    return fig


def tracking_error_figure(result: SimResult, layout, final_window_s: float, T: float, tracking_tol: float):
    """Fig. 7: s1 = y - yr per output, with the final window shaded and P4's tolerance ± tracking_tol."""
    fig, ax = plt.subplots(figsize=(7.5, 3.4))
    for y, r in zip(layout.outputs, layout.references):
        ax.plot(result.t, result.signals[y] - result.signals[r], lw=1.4, marker=_marker(result),
                label=f"s1 = {y} − {r}")
    if len(result.t) and result.t[-1] >= T - final_window_s:  # a run that stopped before it has no final window
        ax.axvspan(T - final_window_s, T, color="0.85", alpha=0.6, label="final window")
    unit = layout.output_signals[0].unit
    for sign in (1, -1):
        ax.axhline(sign * tracking_tol, color="tab:green", ls="-.", lw=1.0,
                   label=f"tolerance ±{tracking_tol:g} {unit} (claims.tracking_tol)" if sign > 0 else None)
    ax.set(xlabel="time t [s]", ylabel=f"tracking error [{unit}]", title="Fig. 7: tracking error")
    _finish(ax, result)
    fig.tight_layout()
    return fig


def control_figure(result: SimResult, layout):
    """The control input u (not in the paper, but the first thing to check)."""
    fig, ax = plt.subplots(figsize=(7.5, 3.0))
    for name in layout.inputs:
        ax.plot(result.t, result.signals[name], lw=1.2, marker=_marker(result), label=name)
    unit = layout.input_signals[0].unit
    ax.set(xlabel="time t [s]", ylabel=f"input [{unit}]", title="Control input")
    _finish(ax, result)
    fig.tight_layout()
    return fig


def run_figures(result: SimResult, layout, final_window_s: float, T: float,
                tracking_tol: float) -> dict[str, Callable[[], "plt.Figure"]]:
    """All figures of one run, by file name, each built when its entry is called.

    The Luenberger observer's estimates are the paper's Figs. 2–5 (``fig2_x1.png`` ...);
    another estimator's are ``estimate_<name>.png``; state feedback gets ``plant_states.png``.
    """
    builders: dict[str, Callable] = {}
    if layout.estimator == "luenberger":
        for k, pair in enumerate(layout.estimates):
            number = k + 2 if len(layout.estimates) == 4 else None
            name = f"fig{k + 2}_{pair.true}.png" if number is not None else f"estimate_{pair.true}.png"
            builders[name] = functools.partial(estimate_figure, result, pair, number)
    elif layout.estimates:
        for pair in layout.estimates:
            builders[f"estimate_{pair.true}.png"] = functools.partial(estimate_figure, result, pair, None)
    else:
        builders["plant_states.png"] = functools.partial(plant_states_figure, result, layout)
    builders["fig6_tracking.png"] = functools.partial(tracking_figure, result, layout)
    builders["fig7_tracking_error.png"] = functools.partial(tracking_error_figure, result, layout, final_window_s, T,
                                                        tracking_tol)
    builders["control_input.png"] = functools.partial(control_figure, result, layout)
    return builders


def write_figures(builders: dict[str, Callable[[], "plt.Figure"]], folder: Path, fork: bool = False,
                  child_timeout_s: float = 120.0) -> list[str]:
    """Build and write every figure (each file atomically); with ``fork``, half of them in a forked process.

    Why: laying out and rendering a figure is slow, on one core; a run's seven are a large part
    of ``python -m flexlab +experiment=paper``, and the machine has a second core.  The
    result never depends on the fork: where the OS cannot fork, the figures are all drawn here,
    and whatever the child did not finish (it failed, or hung past ``child_timeout_s``) is
    drawn again here.  The child dies with this process (:mod:`flexlab.runs.lifeline`): a killed
    run leaves no process behind.
    """
    names = list(builders)
    theirs, ours = names[::2], names[1::2]
    child = None
    if fork and len(names) > 1 and "fork" in multiprocessing.get_all_start_methods():
        child = multiprocessing.get_context("fork").Process(target=_child_write,
                                                            args=(os.getpid(), builders, theirs, folder), daemon=True)
        child.start()
    _write(builders, ours if child is not None else names, folder)
    if child is not None:
        child.join(child_timeout_s)
        if child.is_alive():
            child.terminate()
            child.join()
        if child.exitcode != 0:
            for name in theirs:  # a write cut short leaves its temporary file
                for tmp in infolder.listing(Path(folder), f".{name}.*.tmp"):
                    infolder.remove(tmp)
            _write(builders, theirs, folder)
    return names


def _child_write(parent: int, builders: dict[str, Callable[[], "plt.Figure"]], names: list[str],
                 folder: Path) -> None:
    lifeline.die_with(parent)
    _write(builders, names, folder)


def _write(builders: dict[str, Callable[[], "plt.Figure"]], names: list[str], folder: Path) -> None:
    for name in names:
        fig = builders[name]()
        try:
            runfiles.write_figure(Path(folder) / name, fig)
        finally:
            plt.close(fig)


__all__ = ["plain_log_ticks", "run_figures", "write_figures"]
