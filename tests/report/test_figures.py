"""A run's figures say what they show: each joint's reference its own line, P4's tolerance drawn on the
tracking error, and a run that stopped drawn over the time it was simulated, every output sample visible.

The figures are drawn from results made here (the loop's layout from its config, signals on a grid), so
what each line is can be checked without a simulation."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pytest

from flexlab.report import figures as figs
from flexlab.sim import build_closed_loop
from flexlab.sim.result import SimResult, Status
from tests.support.configs import paper_config


def _result(layout, t_end: float, status=Status.OK, t_stop=None) -> SimResult:
    t = np.arange(0.0, t_end + 1e-9, 0.01)
    signals = {}
    for k, (y, r) in enumerate(zip(layout.outputs, layout.references)):
        signals[r] = np.sin(t + k)
        signals[y] = np.sin(t + k) + 0.01 * (k + 1)
    for name in layout.inputs:
        signals[name] = np.cos(t)
    return SimResult(t=t, states=np.zeros((len(t), 0)), state_names=[], signals=signals, status=status,
                     t_stop=t_stop)


@pytest.fixture(scope="module")
def twolink():
    return build_closed_loop(paper_config("plant=twolink", "reference=sine_twolink", "observer=luenberger_twolink",
                                          "controller=eso_twolink")).layout


@pytest.fixture(scope="module")
def paper():
    return build_closed_loop(paper_config()).layout


def test_each_joints_reference_is_its_own_line(twolink):
    """On the arm the two references were identical black dashes: now each in its joint's colour, labelled."""
    fig = figs.tracking_figure(_result(twolink, 2.0), twolink)
    lines = {line.get_label(): line for line in fig.axes[0].get_lines()}
    references = [lines[f"{r} (reference)"] for r in twolink.references]
    outputs = [lines[f"{y} (output)"] for y in twolink.outputs]
    assert len(references) == 2 and len({ref.get_color() for ref in references}) == 2
    for ref, out in zip(references, outputs):  # a joint's pair: one colour, dashed against solid
        assert ref.get_color() == out.get_color() and ref.get_linestyle() == "--" and out.get_linestyle() == "-"
    plt.close(fig)


def test_the_tracking_error_figure_draws_the_tolerance(paper):
    fig = figs.tracking_error_figure(_result(paper, 20.0), paper, 5.0, 20.0, 0.05)
    ax = fig.axes[0]
    flat = sorted(line.get_ydata()[0] for line in ax.get_lines()
                  if len(set(np.asarray(line.get_ydata(), float))) == 1 and len(line.get_ydata()) == 2)
    assert flat == pytest.approx([-0.05, 0.05])
    assert any("tolerance ±0.05 rad" in text.get_text() for text in ax.get_legend().get_texts())
    plt.close(fig)


def test_a_stopped_run_is_drawn_over_the_time_it_was_simulated(paper):
    """A run diverged at 0.26 s of a 20-s horizon: the axis spans its 27 output samples, each a marker, and
    the stop is named with how many samples there are (the figures had the run squeezed against t = 0)."""
    result = _result(paper, 0.26, Status.DIVERGED, t_stop=0.26)
    assert len(result.t) == 27
    builders = figs.run_figures(result, paper, 5.0, 20.0, 0.05)
    for name in ("fig6_tracking.png", "fig7_tracking_error.png", "control_input.png"):
        fig = builders[name]()
        ax = fig.axes[0]
        low, high = ax.get_xlim()
        assert low == 0.0 and 0.26 < high < 0.3, name
        drawn = [line for line in ax.get_lines() if len(line.get_xdata()) == 27]
        assert drawn and all(line.get_marker() == "." for line in drawn if line.get_label().endswith("(output)")
                             or line.get_label().startswith(("s1", "u")))
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        assert any("diverged at 0.26 s (27 output samples)" in text for text in legend)
        assert "final window" not in legend  # never reached
        plt.close(fig)


def test_a_complete_run_is_drawn_over_the_horizon_without_markers(paper):
    fig = figs.tracking_error_figure(_result(paper, 20.0), paper, 5.0, 20.0, 0.05)
    ax = fig.axes[0]
    assert ax.get_xlim()[1] >= 20.0 and "final window" in [t.get_text() for t in ax.get_legend().get_texts()]
    assert all(line.get_marker() in (None, "None", "") for line in ax.get_lines())
    plt.close(fig)
