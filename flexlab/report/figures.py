"""The paper's Figs. 2–7 from a SimResult, plus the control input.

Figs. 2–5: each state with its estimate (top) and the estimation error
(bottom); Fig. 6: y against yr; Fig. 7: the tracking error s1 = y - yr.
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

from flexlab import lifeline, runfiles  # noqa: E402
from flexlab.sim.result import SimResult  # noqa: E402

STATE_LABELS = {
    1: ("link angle $x_1 = q_1$", "rad"),
    2: ("link velocity $x_2 = \\dot q_1$", "rad/s"),
    3: ("motor angle $x_3 = q_2$", "rad"),
    4: ("motor velocity $x_4 = \\dot q_2$", "rad/s"),
}


def _finish(ax, result: SimResult) -> None:
    """Mark where a diverged/failed run stopped; grid and legend."""
    if result.status.value != "ok" and result.t_stop is not None:
        ax.axvline(result.t_stop, color="crimson", ls=":", lw=1.2, label=f"{result.status.value} at {result.t_stop:.3g} s")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)


def state_figure(result: SimResult, i: int):
    """Fig. (i+1) of the paper: x_i with x̂_i, and e_i = x_i - x̂_i."""
    label, unit = STATE_LABELS[i]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.5, 5.2), sharex=True)
    top.plot(result.t, result.signals[f"x{i}"], lw=1.6, label=f"$x_{i}$ (true)")
    top.plot(result.t, result.signals[f"xhat{i}"], "--", lw=1.4, label=f"$\\hat x_{i}$ (observer)")
    top.set_ylabel(f"$x_{i}$, $\\hat x_{i}$ [{unit}]")
    top.set_title(f"Fig. {i + 1}: {label} and its estimate")
    bottom.plot(result.t, result.signals[f"e{i}"], color="tab:red", lw=1.2, label=f"$e_{i} = x_{i} - \\hat x_{i}$")
    bottom.set_ylabel(f"estimation error [{unit}]")
    bottom.set_xlabel("time t [s]")
    for ax in (top, bottom):
        _finish(ax, result)
    fig.tight_layout()
    return fig


def tracking_figure(result: SimResult):
    """Fig. 6: output y = q1 against the reference yr."""
    fig, ax = plt.subplots(figsize=(7.5, 3.4))
    ax.plot(result.t, result.signals["yr"], "k--", lw=1.4, label="$y_r$ (reference)")
    ax.plot(result.t, result.signals["y"], lw=1.6, label="$y = q_1$ (output)")
    ax.set(xlabel="time t [s]", ylabel="link angle [rad]", title="Fig. 6: tracking of the reference")
    _finish(ax, result)
    fig.tight_layout()
    return fig


def tracking_error_figure(result: SimResult, final_window_s: float, T: float):
    """Fig. 7: s1 = y - yr, with the final window shaded."""
    fig, ax = plt.subplots(figsize=(7.5, 3.4))
    ax.plot(result.t, result.signals["y"] - result.signals["yr"], color="tab:purple", lw=1.4, label="$s_1 = y - y_r$")
    ax.axvspan(T - final_window_s, T, color="0.85", alpha=0.6, label="final window")
    ax.set(xlabel="time t [s]", ylabel="tracking error [rad]", title="Fig. 7: tracking error")
    _finish(ax, result)
    fig.tight_layout()
    return fig


def control_figure(result: SimResult):
    """The control input u (not in the paper, but the first thing to check)."""
    fig, ax = plt.subplots(figsize=(7.5, 3.0))
    ax.plot(result.t, result.signals["u"], color="tab:green", lw=1.2, label="$u$")
    ax.set(xlabel="time t [s]", ylabel="input torque u [N m]", title="Control input")
    _finish(ax, result)
    fig.tight_layout()
    return fig


def run_figures(result: SimResult, final_window_s: float, T: float) -> dict[str, Callable[[], "plt.Figure"]]:
    """All figures of one run, by file name, each built when its entry is called."""
    return {**{f"fig{i + 1}_x{i}.png": functools.partial(state_figure, result, i) for i in range(1, 5)},
            "fig6_tracking.png": functools.partial(tracking_figure, result),
            "fig7_tracking_error.png": functools.partial(tracking_error_figure, result, final_window_s, T),
            "control_input.png": functools.partial(control_figure, result)}


def write_figures(builders: dict[str, Callable[[], "plt.Figure"]], folder: Path, fork: bool = False,
                  child_timeout_s: float = 120.0) -> list[str]:
    """Build and write every figure (each file atomically); with ``fork``, half of them in a forked process.

    Why: a figure takes ~0.2 s to lay out and render, on one core; a run's seven take over a
    second of ``python -m flexlab +experiment=paper``, and the machine has a second core.  The
    result never depends on the fork: where the OS cannot fork, the figures are all drawn here,
    and whatever the child did not finish (it failed, or hung past ``child_timeout_s``) is
    drawn again here.  The child dies with this process (:mod:`flexlab.lifeline`): a killed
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
                for tmp in Path(folder).glob(f".{name}.*.tmp"):
                    tmp.unlink(missing_ok=True)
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


__all__ = ["run_figures", "write_figures"]
