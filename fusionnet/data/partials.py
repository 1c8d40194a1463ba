"""Hidden temporaries of writers (``.<name>.partial-<pid>``, ``.<name>.old-<pid>``): which belong to
dead processes, and removing those."""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

PROGRESS = "progress.json"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


STALE = re.compile(r"^\.(?P<name>.+)\.(?:partial|old)-(?P<pid>\d+)(?:\.[A-Za-z0-9]+)?$")


def remove_stale(folder: Path, name: str | None = None) -> list[Path]:
    """Remove the hidden ``.<name>.partial-<pid>`` / ``.<name>.old-<pid>`` folders and files that
    killed processes left in ``folder`` (any name when ``name`` is None; those of live processes
    are kept); returns what was removed."""
    gone = []
    for p in Path(folder).glob(".*-*"):
        m = STALE.match(p.name)
        if m is None or (name is not None and m["name"] != name):
            continue
        pid = int(m["pid"])
        if pid != os.getpid() and not _alive(pid):
            shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
            gone.append(p)
    return gone
