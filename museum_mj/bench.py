"""`python -m museum_mj.bench`: runs `museum_mj.lab.bench.main`."""

import sys

from museum_mj.lab.bench import main

if __name__ == "__main__":
    sys.exit(main())
