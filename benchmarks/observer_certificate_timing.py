"""How long certifying the observer takes (P1, P2a, P2b), in process and as a cold command.

    python benchmarks/observer_certificate_timing.py

Prints the in-process time of ``pipeline.certify`` (median of 5) for the
paper's gain and a placed one, and the wall time of one cold
``python -m flexlab +experiment=observer_check`` (imports included).
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from flexlab import config as C
from flexlab.jobs.run import simulate as pipeline

REPO = Path(__file__).resolve().parents[1]


def in_process(overrides: list[str], repeats: int = 5) -> float:
    cfg = C.to_typed(C.compose(["+experiment=observer_check", *overrides]))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        pipeline.certify(cfg)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def cold_command() -> float:
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "flexlab", "+experiment=observer_check", f"hydra.run.dir={tmp}/oc"],
                       cwd=REPO, check=True, capture_output=True)
        return time.perf_counter() - start


def main() -> None:
    print(f"certify, paper gain       : {in_process([]):.3f} s (median of 5, in process)")
    print(f"certify, placed gain      : {in_process(['observer.gain=placed']):.3f} s (median of 5, in process)")
    print(f"observer_check, cold start: {cold_command():.2f} s (wall, imports and Hydra included)")


if __name__ == "__main__":
    main()
