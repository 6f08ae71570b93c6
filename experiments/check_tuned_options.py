"""Check that the committed tuned options (conf/controller/*_tuned_15.5.yaml) hold a fair comparison's gains.

Usage: python experiments/check_tuned_options.py GAINS_FILE   (a fair comparison's gains/paper_budget_15.5.yaml)

The scenarios report runs at the committed options, so that it regenerates from the repository alone; when a
new fair comparison tunes other gains, the options must be updated from its gains file before the scenarios
report is made again (experiments/regenerate_reports.sh runs this check between the two).  Exit 1 naming
every gain that differs.
"""

from __future__ import annotations

import math
import sys

import yaml

from flexlab.config import compose, to_typed

OPTIONS = {"nn_dsc": "nn_dsc_tuned_15.5", "backstepping_state": "backstepping_tuned_15.5", "eso": "eso_tuned_15.5"}


def differences(gains: dict) -> list[str]:
    """``label: key option-value != file-value`` for every tuned gain the committed option does not hold."""
    found = []
    for label, option in OPTIONS.items():
        controller = to_typed(compose(["+experiment=paper", f"controller={option}"])).controller
        for key, value in (gains.get(label) or {}).items():
            mine = getattr(controller, key.removeprefix("controller."))
            if not math.isclose(mine, value, rel_tol=1e-9):
                found.append(f"{label}: {key} {mine!r} != {value!r}")
        if label not in gains:
            found.append(f"{label}: not in the gains file")
    return found


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    stale = differences(yaml.safe_load(open(argv[0])) or {})
    for line in stale:
        print(f"conf/controller/{OPTIONS[line.split(':')[0]]}.yaml differs from {argv[0]}: {line}", file=sys.stderr)
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
