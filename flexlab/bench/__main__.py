"""``python -m flexlab.bench [--quick] [--out DIR]``: measure, print a table, write JSON and markdown."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flexlab import runfiles
from flexlab.bench.report import markdown
from flexlab.bench.run import benchmark


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m flexlab.bench", description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("reports/bench"),
                        help="folder for benchmark.json and benchmark.md (default: reports/bench)")
    parser.add_argument("--quick", action="store_true",
                        help="fewer repetitions, a 1,000-run Monte Carlo (a smoke run, not the reported numbers)")
    parser.add_argument("--mc-runs", type=int, default=None,
                        help="runs of the memory Monte Carlos, batch and job (default 10000)")
    parser.add_argument("--workers", type=int, default=2, help="threads of the batch engines (default 2)")
    args = parser.parse_args(argv)
    sizes = dict(repeat=5, alt_repeat=1, batch_n=200, mc_n=1_000, mc_cvodes_n=200, cli_repeat=1,
                 mc_job_n=1_000) if args.quick else {}
    if args.mc_runs is not None:
        if args.mc_runs < 1:
            parser.error(f"--mc-runs = {args.mc_runs} is invalid: must be >= 1")
        sizes["mc_n"] = sizes["mc_job_n"] = args.mc_runs
    result = benchmark(workers=args.workers, **sizes)
    text = markdown(result)
    print(text)
    runfiles.write_json(args.out / "benchmark.json", result)
    runfiles.write_text(args.out / "benchmark.md", text)
    print(f"flexlab.bench: wrote {args.out / 'benchmark.json'} and {args.out / 'benchmark.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
