"""Errors at the command line, one line on stderr and no traceback (set ``HYDRA_FULL_ERROR=1`` for
one): a user error (bad value, missing file, bad config key) exits with status 2; a fault of the
machine (disk full, read-only folder, permission denied) with status 1, naming the path; Ctrl-C
with status 130. Genuine bugs (any other exception) keep their traceback."""

from __future__ import annotations

import errno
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


MACHINE_FAULTS = {errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.EDQUOT, errno.EIO}


def run_reporting_user_errors(prog: str, fn: Callable, *args, **kwargs):
    """``fn(*args, **kwargs)``; a user error prints ``<prog>: error: <message>`` and exits with
    status 2, a machine fault (:data:`MACHINE_FAULTS`) ``<prog>: error: <path>: <reason>`` with
    status 1, Ctrl-C ``<prog>: interrupted`` with status 130."""
    full = os.environ.get("HYDRA_FULL_ERROR") == "1"
    try:
        return fn(*args, **kwargs)
    except KeyboardInterrupt:
        if full:
            raise
        print(f"{prog}: interrupted", file=sys.stderr)
        sys.exit(130)
    except USER_ERRORS as e:
        if full:
            raise
        print(f"{prog}: error: {' '.join(str(e).split())}", file=sys.stderr)
        sys.exit(2)
    except OSError as e:
        if full or e.errno not in MACHINE_FAULTS:
            raise
        where = e.filename or "(unknown path)"
        print(f"{prog}: error: {where}: {e.strerror or os.strerror(e.errno)}", file=sys.stderr)
        sys.exit(1)
