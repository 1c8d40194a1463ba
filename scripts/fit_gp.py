"""Kept for old command lines: ``python scripts/fit_gp.py ...`` is ``fusionnet-fit ...``."""

import sys

from fusionnet.cli.fit import main

if __name__ == "__main__":
    sys.exit(main())
