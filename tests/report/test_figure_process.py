"""A run's figures drawn by a forked process while the claims are judged: every file, whatever the child does."""

from __future__ import annotations

import os
import signal

import pytest

from flexlab import config
from flexlab.jobs.run import simulate
from flexlab.report import figure_process, figures as figs
from flexlab.report.figure_process import FigureProcess

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def outcome():
    return simulate.execute(config.to_typed(config.compose(["+experiment=paper", "sim.T=6", "metrics.final_window_s=2",
                                                            "claims.growth_window_s=2"])))


def _draw(outcome, folder):
    cfg = outcome.cfg
    return FigureProcess(outcome.result, outcome.loop.layout, cfg.metrics.final_window_s, cfg.sim.T, cfg.claims.tracking_tol,
                         folder)


@pytest.mark.slow
def test_the_child_draws_every_figure(outcome, tmp_path):
    job = _draw(outcome, tmp_path)
    assert job.child is not None and job.child.pid != os.getpid()
    names = job.finish()
    cfg = outcome.cfg
    assert names == list(figs.run_figures(outcome.result, outcome.loop.layout, cfg.metrics.final_window_s, cfg.sim.T, cfg.claims.tracking_tol))
    assert len(names) == 7 and all((tmp_path / n).read_bytes()[:8] == PNG for n in names)
    assert job.child.exitcode == 0


@pytest.mark.slow
def test_what_a_failing_child_did_not_draw_is_drawn_here(outcome, tmp_path, monkeypatch):
    parent, real = os.getpid(), figs.run_figures

    def failing_in_the_child(*args):
        builders = real(*args)
        names = list(builders)

        def broken(name):
            def build():
                if os.getpid() != parent and name == names[3]:
                    raise RuntimeError("child failure")
                return builders[name]()
            return build
        return {name: broken(name) for name in names}

    monkeypatch.setattr(figs, "run_figures", failing_in_the_child)
    job = _draw(outcome, tmp_path)
    names = job.finish()
    # the child ends quietly without sending its names (a failure there is the parent's to redo, once)
    assert job.child.exitcode == 0 and len(names) == 7
    assert all((tmp_path / n).read_bytes()[:8] == PNG for n in names)
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind


@pytest.mark.slow
def test_a_single_run_draws_its_figures_while_judging(outcome, tmp_path):
    run = tmp_path / "run"
    late = simulate.execute(outcome.cfg, figures_to=run / "figures")
    assert late.figures is not None
    written = simulate.write(late, run)
    assert sorted(p.name for p in written.figures.iterdir()) == sorted(late.figures.finish())
    assert "figures (forked, during the claims)" in late.timings


def test_log_error_axes_are_labelled_in_plain_text(outcome):
    """The |error| panels label their decades as text (no mathtext to parse), several of them."""
    cfg = outcome.cfg
    builders = figs.run_figures(outcome.result, outcome.loop.layout, cfg.metrics.final_window_s, cfg.sim.T, cfg.claims.tracking_tol)
    fig = builders["fig3_x2.png"]()
    try:
        fig.canvas.draw()
        bottom = fig.axes[1]
        assert bottom.get_yscale() == "log"
        low, high = bottom.get_ylim()
        shown = [(tick, label.get_text()) for tick, label in zip(bottom.get_yticks(), bottom.get_yticklabels())
                 if label.get_text() and low <= tick <= high]
        assert len(shown) >= 3 and not any("$" in text for _, text in shown)
        for tick, text in shown:  # each label is the number at its tick
            assert float(text.replace("\u2212", "-")) == pytest.approx(tick, rel=1e-9)
    finally:
        figs.plt.close(fig)


@pytest.mark.slow
def test_a_child_standing_by_draws_the_next_runs_figures(outcome, tmp_path):
    """stand_by() forks before the run exists; the next FigureProcess sends it the run and it draws every figure."""
    figure_process.stand_by()
    waiting = figure_process._standing_by.process
    assert waiting.is_alive()
    job = _draw(outcome, tmp_path)
    assert job.child is waiting and figure_process._standing_by is None  # taken, not forked anew
    names = job.finish()
    assert len(names) == 7 and all((tmp_path / n).read_bytes()[:8] == PNG for n in names)
    assert waiting.exitcode == 0


@pytest.mark.slow
def test_a_dead_child_standing_by_costs_no_figure(outcome, tmp_path):
    figure_process.stand_by()
    waiting = figure_process._standing_by.process
    os.kill(waiting.pid, signal.SIGKILL)
    waiting.join()
    job = _draw(outcome, tmp_path)
    names = job.finish()
    assert job.child is waiting and waiting.exitcode == -signal.SIGKILL
    assert len(names) == 7 and all((tmp_path / n).read_bytes()[:8] == PNG for n in names)


def test_an_unused_child_standing_by_ends_when_released():
    figure_process.stand_by()
    waiting = figure_process._standing_by.process
    figure_process.release()
    assert not waiting.is_alive() and waiting.exitcode == 0 and figure_process._standing_by is None


@pytest.mark.parametrize("overrides, sweeping, forks", [
    (["+experiment=paper"], False, True),
    (["+experiment=paper"], True, False),  # a sweep's job draws its figures itself
    (["+experiment=paper", "run.figures=false"], False, False),
    (["+experiment=observer_check"], False, False),
    (["+experiment=montecarlo"], False, False),
    (["+experiment=baselines"], False, False),
])
def test_only_a_single_run_with_figures_keeps_the_child_standing_by(overrides, sweeping, forks):
    """python -m flexlab forks the figure child before composing; a job that draws no run figures lets it go."""
    from flexlab.jobs.kinds import kind_of

    typed = config.to_typed(config.compose(overrides))
    assert kind_of(typed).draws_forked_figures(typed, sweeping) is forks
