"""`python -m museum_mj.fidelity`: runs `museum_mj.lab.fidelity.main`."""

import sys

from museum_mj.lab.fidelity import main

if __name__ == "__main__":
    sys.exit(main())
