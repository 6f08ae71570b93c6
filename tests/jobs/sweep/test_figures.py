"""Sweep figures a reader can read: units on every axis, log axes over decades, a far outlier marked at the
edge with its value instead of flattening the rest, legends below the panels."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

import flexlab
from flexlab.jobs.sweep import figures, labels
from flexlab.jobs.sweep.aggregate import SweepTable

TAU3 = [1.0, 2.0, 3.0, 5.0, 10.0]


def table(values: dict[str, list], param="controller.tau3", xs=TAU3, status=None) -> SweepTable:
    frame = pd.DataFrame({"job": range(len(xs)), param: xs, "status": status or ["ok"] * len(xs), **values})
    return SweepTable(frame=frame, swept=[param], fixed={}, metrics=list(values), claims=[], planned=len(xs))


def test_value_axis_is_log_over_decades_and_linear_otherwise():
    assert figures.value_axis([1e-3, 1e-2, 0.1, 1.0, 10.0]).log
    assert not figures.value_axis([1.0, 1.5, 2.0, 2.5, 3.0]).log
    assert not figures.value_axis([-1.0, 1e-3, 10.0, 100.0]).log  # not all positive: no logarithm
    assert figures.value_axis([np.nan, np.nan]).low is None


def test_value_axis_leaves_a_far_outlier_outside_and_flags_it():
    values = [0.10, 0.12, 0.11, 0.13, 0.115, 118.0]
    axis = figures.value_axis(values)
    assert not axis.log and list(axis.outliers) == [False] * 5 + [True]
    assert 0.13 < axis.high < 1.0 and axis.low < 0.10
    assert axis.clipped(118.0) == "high" and axis.clipped(0.12) is None
    low = figures.value_axis([5.0, 5.1, 5.2, 4.9, 5.05, -300.0])
    assert low.clipped(-300.0) == "low" and low.low > -300.0
    # A spread that a log axis shows whole is not clipped: 0.07 .. 2.6 plus 118 span 3.2 decades.
    assert figures.value_axis([0.069, 0.085, 0.1, 0.2, 1.04, 2.56, 118.0]).low is None
    assert figures.value_axis([1.0, 2.0, 500.0]).low is None  # too few values to call one an outlier


def test_an_outlier_is_a_marker_at_the_edge_with_its_value():
    fig = figures.metric_figure(table({"max_abs_s1_final": [0.10, 0.12, 0.11, 0.13, 118.0]}),
                                "controller.tau3", ["max_abs_s1_final"], {})
    ax = fig.axes[0]
    low, high = ax.get_ylim()
    assert high < 1.0, "the outlier must not set the range"
    assert any(t.get_text() == "118" for t in ax.texts)
    assert ax.get_ylabel() == "max |s1| over the final window [rad]"
    assert ax.get_xlabel() == "controller.tau3 [s]"
    plt.close(fig)


def test_legends_sit_below_the_panels(tmp_path):
    frame = table({"max_abs_s1_final": [0.1, 0.2, 0.3, 0.2, 0.1] * 2, "max_abs_u": [14.0, 15, 16, 15, 14] * 2},
                  xs=TAU3 * 2)
    frame.frame["controller.tau4"] = [1.0] * 5 + [2.0] * 5
    frame.swept.append("controller.tau4")
    fig = figures.metric_figure(frame, "controller.tau3", ["max_abs_s1_final", "max_abs_u"], {})
    fig.savefig(tmp_path / "f.png")  # lays the figure out
    renderer = fig.canvas.get_renderer()
    legend = fig.legends[0].get_window_extent(renderer)
    for ax in fig.axes:
        if ax.get_visible():
            box = ax.get_tightbbox(renderer)
            assert legend.y1 <= box.y0 + 1, "the legend overlaps a panel"
    assert {t.get_text() for t in fig.legends[0].get_texts()} == {"controller.tau4=1.0", "controller.tau4=2.0"}
    plt.close(fig)


def test_jobs_without_a_value_are_crosses_and_categories_are_points():
    fig = figures.metric_figure(table({"max_abs_u": [14.0, 15.0, 16.0]}, param="controller", xs=["eso", "nn_dsc", "b"],
                                      status=["ok", "ok", "diverged"]), "controller", ["max_abs_u"], {})
    ax = fig.axes[0]
    markers = {line.get_marker() for line in ax.lines}
    assert "x" in markers and "o" in markers and not ax.patches  # points and a cross, no bars
    assert [t.get_text() for t in ax.get_xticklabels()] == ["b", "eso", "nn_dsc"]
    plt.close(fig)


@pytest.fixture(scope="module")
def job_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("units") / "0"
    flexlab.run(["+experiment=paper", "controller=eso", "sim.T=2", "metrics.final_window_s=1",
                 "run.figures=false"]).write(folder)
    return folder


def test_units_come_from_the_loop_a_job_ran(job_dir, tmp_path):
    units = labels.loop_units([tmp_path / "not_a_job", job_dir])
    assert units["x2"] == "rad/s" and units["u"] == "N m" and units["plant.K"] == "N m/rad"
    assert units["ez2"] == "rad/s"  # the ESO's own error signals
    assert labels.metric_label("max_abs_ez2_final", units) == "max |ez2| over the final window [rad/s]"
    assert labels.metric_label("rms_s1_final", units) == "RMS of s1 over the final window [rad]"
    assert labels.metric_label("fraction_bounded", units) == "fraction of runs bounded (0–1)"
    assert labels.metric_label("something_new", units) == "something_new"
    assert labels.key_label("plant.K", units) == "plant.K [N m/rad]"
    assert labels.key_label("controller.c1", units) == "controller.c1"  # no unit known: none invented
    assert labels.loop_units([tmp_path]) == {}


def test_a_ten_panel_figure_keeps_its_text_readable():
    """Ten metrics (as +experiment=ablate_* report them): two panels a row, no text below 9 pt, a figure no
    wider than 11.5 in (it is shown at page width; three panels a row at 7 pt were unreadable)."""
    names = [f"metric_{k}" for k in range(10)]
    fig = figures.metric_figure(table({n: [0.1 * (k + 1), 0.2, 0.3, 0.4, 0.5] for k, n in enumerate(names)}),
                                "controller.tau3", names, {})
    fig.canvas.draw()
    visible = [a for a in fig.axes if a.get_visible()]
    assert len(visible) == 10 and fig.get_figwidth() <= 11.5
    assert len({round(a.get_position().x0, 3) for a in visible}) == 2
    texts = [t for t in fig.findobj(plt.Text) if t.get_visible() and t.get_text().strip()]
    assert texts and min(t.get_fontsize() for t in texts) >= 9
    plt.close(fig)
