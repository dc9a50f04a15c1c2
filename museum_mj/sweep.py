"""`python -m museum_mj.sweep`: runs `museum_mj.lab.sweep.main`."""

import sys

from museum_mj.lab.sweep import main

if __name__ == "__main__":
    sys.exit(main())
