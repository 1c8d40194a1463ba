"""User errors at the command line: one line on stderr and exit status 2, no traceback (set
``HYDRA_FULL_ERROR=1`` for one). Genuine bugs (any other exception) keep their traceback."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

from hydra.errors import InstantiationException
from omegaconf.errors import OmegaConfBaseException

USER_ERRORS = (
    ValueError,
    FileNotFoundError,
    FileExistsError,
    NotADirectoryError,
    InstantiationException,
    OmegaConfBaseException,
)


def run_reporting_user_errors(prog: str, fn: Callable, *args, **kwargs):
    """``fn(*args, **kwargs)``; a user error (bad value, missing file, bad config key) prints
    ``<prog>: error: <message>`` and exits with status 2."""
    try:
        return fn(*args, **kwargs)
    except USER_ERRORS as e:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        msg = " ".join(str(e).split())
        print(f"{prog}: error: {msg}", file=sys.stderr)
        sys.exit(2)
