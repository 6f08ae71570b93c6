"""``python -m flexlab.runs [FOLDER] [--csv]``: list the runs and sweep jobs under a folder (:mod:`flexlab.runs.listing`)."""

import sys

from flexlab.runs.listing import main

if __name__ == "__main__":
    sys.exit(main())
