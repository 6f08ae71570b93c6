"""``python -m flexlab.report <sweep_dir>``: (re)write a sweep's comparison report from its folder."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flexlab import publish
from flexlab.sweep.report import PRIMARY_METRIC, write_sweep_report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m flexlab.report", description=__doc__)
    parser.add_argument("sweep_dir", type=Path, help="a multirun folder (holding multirun.yaml and 0/, 1/, ...)")
    parser.add_argument("--primary", default=PRIMARY_METRIC, help="metric to rank jobs by (smaller is better)")
    parser.add_argument("--maximize", action="store_true", help="larger primary metric is better")
    parser.add_argument("--publish", type=Path, default=None,
                        help="then publish the report to this folder (as python -m flexlab.publish SWEEP_DIR --to DIR)")
    args = parser.parse_args(argv)
    try:
        folder = write_sweep_report(args.sweep_dir, args.primary, maximize=args.maximize)
    except FileNotFoundError as err:
        print(f"flexlab.report: {err}", file=sys.stderr)
        return 2
    print(f"flexlab.report: {folder.report}")
    if args.publish is not None:
        try:
            print(f"flexlab.report: published -> {publish.publish(folder.root, args.publish)}")
        except publish.PublishError as err:
            print(f"flexlab.report: not published: {err}", file=sys.stderr)
            return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
