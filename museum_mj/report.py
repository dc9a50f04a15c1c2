"""`python -m museum_mj.report`: runs `museum_mj.lab.report.main`."""

import sys

from museum_mj.lab.report import main

if __name__ == "__main__":
    sys.exit(main())
