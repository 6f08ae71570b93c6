"""``python -m flexlab.rerender DIR [--csv] [--primary M] [--maximize] [--publish TARGET]``: re-render a report.

The command users type keeps a short name here; what it does is :mod:`flexlab.jobs.rerender` (it
reads a run back and draws it as the run job does, or reports a sweep as its callback does).
"""

import sys

from flexlab.jobs.rerender import main

if __name__ == "__main__":
    sys.exit(main())
