"""``python -m flexlab.publish RUN_DIR [--to DIR] [--allow-dirty]``: publish a finished result.

The command users type (and ``experiments/regenerate_reports.sh``) keeps its short name here; what
publishing does is :mod:`flexlab.runs.publish`.
"""

import sys

from flexlab.runs.publish import main

if __name__ == "__main__":
    sys.exit(main())
