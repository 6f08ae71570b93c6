"""A run's figures drawn in a forked process while the run goes on (claims, its other files).

Why: drawing a run's seven figures takes ~0.9 s on one core and judging its claims ~0.9 s (the
observer LMI and the imports it needs); a single run has two cores.  A :class:`FigureProcess` forks right
after the simulation; the child imports matplotlib itself (this module does not), draws every figure of
:func:`flexlab.report.figures.run_figures` into the run folder, each file atomically, and sends back
their names.  :meth:`FigureProcess.finish` waits for it; whatever the child did not write (it
failed, was killed, or hung past the timeout) is drawn here, so the files never depend on the fork.
The child dies with the run (:mod:`flexlab.lifeline`).  Without ``fork`` the figures are drawn at
:meth:`~FigureProcess.finish`.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from pathlib import Path

from flexlab import lifeline
from flexlab.sim.result import SimResult


def _draw(result: SimResult, layout, final_window_s: float, T: float, folder: Path, names=None) -> list[str]:
    from flexlab.report import figures as figs

    builders = figs.run_figures(result, layout, final_window_s, T)
    figs._write(builders, list(builders) if names is None else names, folder)
    return list(builders)


def _child(parent: int, connection, args) -> None:
    lifeline.die_with(parent)
    connection.send(_draw(*args))
    connection.close()


class FigureProcess:
    """The figures of one run being drawn by a forked child; ``finish()`` returns their names."""

    def __init__(self, result: SimResult, layout, final_window_s: float, T: float, folder: Path,
                 child_timeout_s: float = 120.0):
        self.args, self.started = (result, layout, final_window_s, T, Path(folder)), time.perf_counter()
        self.timeout, self.child, self._names = child_timeout_s, None, None
        if "fork" in multiprocessing.get_all_start_methods():
            context = multiprocessing.get_context("fork")
            self._receive, send = context.Pipe(duplex=False)
            self.child = context.Process(target=_child, args=(os.getpid(), send, self.args), daemon=True)
            self.child.start()
            send.close()

    def finish(self) -> list[str]:
        """Wait for the child; draw here whatever it did not finish; the names of every figure (once)."""
        if self._names is not None:
            return self._names
        names = None
        if self.child is not None:
            if self._receive.poll(self.timeout):
                try:
                    names = self._receive.recv()
                except EOFError:  # the child died before it sent its names
                    names = None
            self.child.join(0 if names is None else self.timeout)
            if self.child.is_alive():
                self.child.terminate()
                self.child.join()
            if self.child.exitcode != 0:
                names = None
        if names is None:
            for tmp in self.args[-1].glob(".*.png.*.tmp"):  # a write cut short leaves its temporary file
                tmp.unlink(missing_ok=True)
            names = _draw(*self.args)
        self._names = names
        return names

