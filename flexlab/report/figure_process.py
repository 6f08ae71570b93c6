"""A run's figures drawn in a forked process while the run goes on (claims, its other files).

Why: drawing a run's seven figures and judging its claims (the observer LMI and the imports it
needs) take about as long as each other, each on one core, and a single run has two cores (the
benchmark, ``python -m flexlab.bench``, measures them).  A :class:`FigureProcess` is a
forked child that draws every figure of :func:`flexlab.report.figures.run_figures` into the run
folder, each file atomically, and sends back their names.  :meth:`FigureProcess.finish` waits for
it; whatever the child did not write (it failed, was killed, or hung past the timeout) is drawn
here, so the files never depend on the fork.  The child dies with the run (:mod:`flexlab.runs.lifeline`).

:func:`stand_by` forks that child before the config is even composed (``python -m flexlab`` does, for
a single run): it imports matplotlib while the parent composes and simulates, and then waits for
its run's data, which the next :class:`FigureProcess` sends it.  Where the OS cannot fork, the
figures are drawn at :meth:`~FigureProcess.finish`.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from pathlib import Path

from flexlab.runs import infolder, lifeline
from flexlab.sim.result import SimResult


def _draw(result: SimResult, layout, final_window_s: float, T: float, tracking_tol: float, folder: Path,
          names=None) -> list[str]:
    from flexlab.report import figures as figs  # matplotlib: imported in the child, while the parent works

    builders = figs.run_figures(result, layout, final_window_s, T, tracking_tol)
    figs._write(builders, list(builders) if names is None else names, folder)
    return list(builders)


def _receive(jobs, into: list) -> None:
    try:
        into.append(jobs.recv())
    except EOFError:  # released: no run of this process drew figures
        pass


def _child(parent: int, jobs, names, parents_ends) -> None:
    """Import matplotlib, wait for the run's figure arguments, draw, send the names back; without a job, end.

    The job is read by a thread from the start, so that the parent's send never waits for the imports.
    A drawing that fails sends no names: the parent then draws the figures itself, and its error is the
    run's (one message, not the child's traceback beside it).
    The parent's ends of both pipes are closed here first: a job pipe still open in this process
    would never end, and a released child would wait forever.
    """
    lifeline.die_with(parent)
    for end in parents_ends:
        end.close()
    job: list = []
    reader = threading.Thread(target=_receive, args=(jobs, job), daemon=True)
    reader.start()
    from flexlab.report import figures  # noqa: F401 - the point: imported while the parent works

    reader.join()
    if job:
        try:
            names.send(_draw(*job[0]))
        except Exception:  # noqa: BLE001 - a full disk, say: the parent draws again and says why, once
            pass
    names.close()


class _Child:
    """A forked :func:`_child`, its job pipe (parent's end) and its answer pipe (parent's end)."""

    def __init__(self):
        context = multiprocessing.get_context("fork")
        jobs_out, self.jobs = context.Pipe(duplex=False)
        self.names, names_in = context.Pipe(duplex=False)
        self.process = context.Process(target=_child, args=(os.getpid(), jobs_out, names_in, (self.jobs, self.names)),
                                       daemon=True)
        self.process.start()
        jobs_out.close()
        names_in.close()


_standing_by: _Child | None = None  # forked by stand_by(), taken by the next FigureProcess


def stand_by() -> None:
    """Fork the next :class:`FigureProcess`'s child now, so that its imports overlap the parent's work."""
    global _standing_by
    if _standing_by is None and "fork" in multiprocessing.get_all_start_methods():
        _standing_by = _Child()


def release() -> None:
    """End a child :func:`stand_by` forked that no run took (a job that draws no run figures)."""
    global _standing_by
    if _standing_by is not None:
        child, _standing_by = _standing_by, None
        child.jobs.close()
        child.process.join()


class FigureProcess:
    """The figures of one run being drawn by a forked child; ``finish()`` returns their names."""

    def __init__(self, result: SimResult, layout, final_window_s: float, T: float, tracking_tol: float,
                 folder: Path, child_timeout_s: float = 120.0):
        global _standing_by
        self.args = (result, layout, final_window_s, T, tracking_tol, Path(folder))
        self.started = time.perf_counter()
        self.timeout, self.child, self._names = child_timeout_s, None, None
        if _standing_by is None:
            stand_by()
        if _standing_by is not None:
            child, _standing_by = _standing_by, None
            try:
                child.jobs.send(self.args)
            except OSError:  # the child standing by has died: finish() draws here
                pass
            child.jobs.close()
            self.child, self._receive = child.process, child.names

    def finish(self) -> list[str]:
        """Wait for the child; draw here whatever it did not finish; the names of every figure (once)."""
        if self._names is not None:
            return self._names
        names = None
        if self.child is not None:
            answered = self._receive.poll(self.timeout)  # its names, or its end of the pipe closed
            if answered:
                try:
                    names = self._receive.recv()
                except EOFError:  # the child ended (or died) without sending its names
                    names = None
            # A child that answered is ending: wait for it (one that closed the pipe may not have exited
            # yet, and ending it then would report a signal for a child that failed quietly).
            self.child.join(self.timeout if answered else 0)
            if self.child.is_alive():
                self.child.terminate()
                self.child.join()
            if self.child.exitcode != 0:
                names = None
        if names is None:
            for tmp in infolder.listing(self.args[-1], ".*.png.*.tmp"):  # a write cut short leaves its temporary file
                infolder.remove(tmp)
            names = _draw(*self.args)
        self._names = names
        return names
