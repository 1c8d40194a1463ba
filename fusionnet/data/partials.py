"""Hidden temporaries of writers (``.<name>.partial-<pid>``, ``.<name>.old-<pid>``): which belong to
dead processes, and removing those."""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import numpy as np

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


def temporary_for(path: Path) -> Path:
    """The hidden temporary a writer of ``path`` uses: ``.<stem>.partial-<pid><suffix>`` beside it
    (a dead writer's is found and removed by :func:`remove_stale`)."""
    path = Path(path)
    return path.with_name(f".{path.stem}.partial-{os.getpid()}{path.suffix}")


def named(error: OSError, path: str | Path) -> OSError:
    """``error`` naming ``path`` where it names no file (a write into an open file: numpy's zip
    writer on a full disk says only "No space left on device")."""
    if error.filename is not None:
        return error
    return OSError(error.errno, error.strerror or os.strerror(error.errno or 0), str(path))


def _atomic(path: Path, write) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_for(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)  # a full disk leaves no temporary behind
        raise named(e, path) from e
    except BaseException:
        tmp.unlink(missing_ok=True)  # nor does Ctrl-C
        raise
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary renamed into place: a reader sees the old
    file or the new one, never a part."""
    return _atomic(Path(path), lambda tmp: tmp.write_text(text))


def write_npz_atomic(path: str | Path, compressed: bool = False, **arrays) -> Path:
    """``np.savez`` (``np.savez_compressed`` when ``compressed``) of ``arrays`` to ``path`` through a
    temporary renamed into place."""
    save = np.savez_compressed if compressed else np.savez

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            save(fh, **arrays)

    return _atomic(Path(path), write)
