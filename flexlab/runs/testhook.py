"""Named points where a test can stop a job: ``FLEXLAB_TEST_PAUSE_AT=<stage>``.

Crash-safety tests must interrupt a job at a known point, not after a guessed
delay.  A process that reaches the stage named in ``FLEXLAB_TEST_PAUSE_AT``
writes its pid into the file ``$FLEXLAB_TEST_PAUSED`` (if set) and waits there
until it is killed, so the test kills it exactly at that point.  Stages:
``writing:<file name>`` when a file's temporary copy is complete but not yet
renamed, ``wrote:<file name>`` after it is renamed into place and
``row:<table name>`` after a row is streamed (:mod:`flexlab.runs.runfiles`), ``trial:<k>`` inside a tuning
search's trial k, its gains drawn and not yet run (:mod:`flexlab.jobs.tune.search`), ``round:<i>:<n>`` after
a falsification job recorded search i's rounds up to its n-th simulation (:mod:`flexlab.jobs.falsify.journal`).
With the variable unset (always, outside tests) :func:`reached` returns at once.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

STAGE = "FLEXLAB_TEST_PAUSE_AT"
ANNOUNCE = "FLEXLAB_TEST_PAUSED"


def reached(stage: str) -> None:
    """Wait here forever if a test asked to stop at ``stage``."""
    if os.environ.get(STAGE) != stage:
        return
    if announce := os.environ.get(ANNOUNCE):
        tmp = Path(f"{announce}.{os.getpid()}.tmp")
        tmp.write_text(f"{os.getpid()}\n")
        os.replace(tmp, announce)
    while True:
        time.sleep(60)
