"""What a long job is doing, on stderr: a phase names itself once it has lasted a second, a search its progress.

A run's phases (building and compiling the loop, simulating, judging the claims, drawing the figures)
each print ``flexlab: <what> ...`` when they are still going after :data:`AFTER_S` seconds, so a short
run says nothing more than before and a long one is never silent for long.  Steps of a long job (a
scenario of a comparison, a search of a fair comparison) are announced as they start
(:func:`announce`).  Everything goes to stderr, so a job's summary lines on stdout stay as they were;
``run.progress=false`` turns it all off.
"""

from __future__ import annotations

import sys
import threading
from contextlib import contextmanager
from typing import Iterator

AFTER_S = 1.0  # a phase shorter than this says nothing


def duration(seconds: float) -> str:
    """'42 s', '3 min 05 s', '2 h 10 min'."""
    seconds = max(0, int(round(seconds)))
    if seconds < 60:
        return f"{seconds} s"
    if seconds < 3600:
        return f"{seconds // 60} min {seconds % 60:02d} s"
    return f"{seconds // 3600} h {seconds % 3600 // 60:02d} min"


def announce(line: str, enabled: bool = True) -> None:
    """``flexlab: <line>`` on stderr now (unless ``enabled`` is false)."""
    if enabled:
        print(f"flexlab: {line}", file=sys.stderr, flush=True)


@contextmanager
def phase(what: str, enabled: bool = True, after: float | None = None) -> Iterator[None]:
    """Say ``flexlab: <what> ...`` on stderr if the body is still running after ``after`` seconds
    (default :data:`AFTER_S`; 0: at once)."""
    after = AFTER_S if after is None else after
    if not enabled or after <= 0:
        announce(f"{what} ...", enabled)
        yield
        return
    timer = threading.Timer(after, announce, args=(f"{what} ...",))
    timer.daemon = True  # never keeps a finished process alive
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
