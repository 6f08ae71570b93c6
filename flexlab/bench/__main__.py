"""``python -m flexlab.bench [--quick] [--out DIR] [--publish]``: measure, print a table, write JSON and markdown.

The numbers go to a folder of their own (default ``experiments/bench/<date>_<time>_<pid>/``).
Only a full run asked with ``--publish`` also replaces the committed ``reports/bench/``, and
only from a clean commit, as every published report (:mod:`flexlab.runs.publish`); a ``--quick``
run is a smoke test, says so, and is never published.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import sys
from pathlib import Path

from flexlab.runs import provenance, publish, runfiles
from flexlab.bench.report import markdown
from flexlab.bench.run import SECTIONS, benchmark

PUBLISHED = Path("reports/bench")
FILES = ("benchmark.json", "benchmark.md")


def default_out() -> Path:
    """A new folder for this benchmark's results under experiments/bench/."""
    return Path("experiments/bench") / f"{dt.datetime.now():%Y-%m-%d_%H-%M-%S}_{os.getpid()}"


def section_summary(entry: dict) -> str:
    """The headline number of one section's results, for its progress line."""
    def seconds(v: float) -> str:
        return f"{v:.3g} s" if v >= 1 else f"{v * 1e3:.3g} ms"

    for key, text in (("median_s", lambda v: f"median {seconds(v)}"), ("sims_per_s", lambda v: f"{v:.4g} sims/s"),
                      ("peak_tree_rss_mib", lambda v: f"peak RSS {v:.0f} MiB"),
                      ("peak_rss_mib", lambda v: f"peak RSS {v:.0f} MiB"),
                      ("ablate_tau_s", lambda v: f"ablate_tau {seconds(v)}"),
                      ("symbolic_build_s", lambda v: f"symbolic build {seconds(v)}")):
        if isinstance(entry.get(key), (int, float)):
            return f": {text(entry[key])}"
    nested = {k: v for k, v in entry.items() if isinstance(v, dict)}
    if not nested:
        return ""
    name, first = next(iter(nested.items()))
    return f": {len(nested)} routes; {name}{section_summary(first)}"


def announce(section: str, entry: dict, seconds: float) -> None:
    """One stderr line as each section completes (the full benchmark takes minutes)."""
    k = SECTIONS.index(section) + 1
    print(f"flexlab.bench: [{k}/{len(SECTIONS)}] {section} done in {seconds:.1f} s{section_summary(entry)}",
          file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    """``python -m flexlab.bench``: run the sections, write benchmark.json and benchmark.md, publish when asked."""
    parser = argparse.ArgumentParser(prog="python -m flexlab.bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=None,
                        help="folder for benchmark.json and benchmark.md (default: experiments/bench/<date>_<time>_<pid>)")
    parser.add_argument("--quick", action="store_true",
                        help="fewer repetitions, a 1,000-run Monte Carlo (a smoke run, not the reported numbers)")
    parser.add_argument("--publish", action="store_true",
                        help=f"also write the full run's numbers to the committed {PUBLISHED}/ (clean commit only)")
    parser.add_argument("--mc-runs", type=int, default=None,
                        help="runs of the memory Monte Carlos, batch and job (default 10000)")
    parser.add_argument("--workers", type=int, default=2, help="threads of the batch engines (default 2)")
    args = parser.parse_args(argv)
    if args.quick and args.publish:
        parser.error("--publish is for the full benchmark: --quick numbers are a smoke run")
    if args.publish:
        try:
            publish.check_target(PUBLISHED)
            publish.refuse_dirty_tree()
        except publish.PublishError as err:
            print(f"flexlab.bench: {err}", file=sys.stderr)
            return 2
    sizes = dict(repeat=5, alt_repeat=1, batch_n=200, mc_n=1_000, mc_cvodes_n=200, cli_repeat=1,
                 mc_job_n=1_000, gain_values=4, falsify_n=500,
                 sweep_grid=("hydra.sweeper.params=null", "controller.tau3=1.0,3.0", "controller.tau4=0.5,2.0")
                 ) if args.quick else {}
    if args.mc_runs is not None:
        if args.mc_runs < 1:
            parser.error(f"--mc-runs = {args.mc_runs} is invalid: must be >= 1")
        sizes["mc_n"] = sizes["mc_job_n"] = args.mc_runs
    out = args.out or default_out()
    print(f"flexlab.bench: {len(SECTIONS)} sections ({', '.join(SECTIONS)}); each is reported as it completes",
          file=sys.stderr, flush=True)
    result = benchmark(workers=args.workers, progress=announce, **sizes)
    result["mode"] = "quick (smoke) run" if args.quick else "full"
    result["git"] = provenance.git_state()
    text = markdown(result)
    print(text)
    runfiles.write_json(out / FILES[0], result)
    runfiles.write_text(out / FILES[1], text)
    print(f"flexlab.bench: {result['mode']}: wrote {out / FILES[0]} and {out / FILES[1]}", file=sys.stderr)
    if args.publish:
        for name in FILES:
            runfiles.copy_file(out / name, PUBLISHED / name)
        print(f"flexlab.bench: published -> {PUBLISHED}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
