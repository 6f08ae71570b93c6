"""``python -m flexlab.compare RUN_A RUN_B [...] [--out FOLDER]``: finished runs side by side.

The command users type keeps a short name here; what it does is :mod:`flexlab.report.runs_compared`.
"""

import sys

from flexlab.report.runs_compared import main

if __name__ == "__main__":
    sys.exit(main())
