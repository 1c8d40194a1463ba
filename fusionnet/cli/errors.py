"""Errors at the command line, one line on stderr and no traceback (set ``HYDRA_FULL_ERROR=1`` for
one): a user error (bad value, missing file, bad config key) exits with status 2; a fault of the
machine (disk full, read-only folder, permission denied) with status 1, naming the path; Ctrl-C
with status 130. Genuine bugs (any other exception) keep their traceback."""

from __future__ import annotations

import difflib
import errno
import os
import re
import shutil
import sys
from collections.abc import Callable

from hydra.errors import InstantiationException
from omegaconf.errors import OmegaConfBaseException

from fusionnet import config
from fusionnet.cli.entry import interrupted, work_begins
from fusionnet.config import CONFIG_DIR, group_options

USER_ERRORS = (
    ValueError,
    FileNotFoundError,
    FileExistsError,
    NotADirectoryError,
    InstantiationException,
    OmegaConfBaseException,
)


MACHINE_FAULTS = {errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.EDQUOT, errno.EIO}


def remove_if_unfinished(folder) -> None:
    """Remove a run folder that holds nothing but logs, empty folders and Hydra's ``.hydra/`` (a run that failed or
    was interrupted before writing any result leaves no folder behind)."""
    from pathlib import Path

    folder = Path(folder)
    if not folder.is_dir():
        return

    def empty_dir(p):
        return p.is_dir() and not any(p.iterdir())

    if all(p.name == ".hydra" or p.suffix == ".log" or empty_dir(p) for p in folder.iterdir()):
        shutil.rmtree(folder, ignore_errors=True)


def run_reporting_user_errors(prog: str, fn: Callable, *args, cleanup: Callable | None = None, **kwargs):
    """``fn(*args, **kwargs)``; a user error prints ``<prog>: error: <message>`` and exits with
    status 2, a machine fault (:data:`MACHINE_FAULTS`) ``<prog>: error: <path>: <reason>`` with
    status 1, Ctrl-C ``<prog>: interrupted`` with status 130."""
    full = os.environ.get("HYDRA_FULL_ERROR") == "1"
    work_begins()
    try:
        return fn(*args, **kwargs)
    except (KeyboardInterrupt, Exception) as e:
        if full:
            raise
        if isinstance(e, KeyboardInterrupt) or interrupted():  # an error after Ctrl-C is its consequence
            _tidy(cleanup)
            print(f"{prog}: interrupted", file=sys.stderr)
            sys.exit(130)
        if isinstance(e, USER_ERRORS):
            _tidy(cleanup)
            print(f"{prog}: error: {' '.join(user_message(e).split())}", file=sys.stderr)
            sys.exit(2)
        if isinstance(e, OSError) and e.errno in MACHINE_FAULTS:
            _tidy(cleanup)
            where = e.filename or "(unknown path)"
            print(f"{prog}: error: {where}: {e.strerror or os.strerror(e.errno)}", file=sys.stderr)
            sys.exit(1)
        raise


def require_sequence_folder(path) -> None:
    """A sequence folder's manifest, checked before torch is imported (the same message as
    :class:`fusionnet.data.sequence.Sequence`)."""
    if not os.path.isfile(os.path.join(path, "manifest.json")):
        raise FileNotFoundError(f"not a sequence folder (no manifest.json): {path}")


def user_message(e: BaseException) -> str:
    """The message of a user error; a setting refused by a constructor as ``<config key>: <reason>``
    (not Hydra's ``Error in call to target ...`` wrapper)."""
    cause = e.__cause__
    if isinstance(e, InstantiationException) and isinstance(cause, ValueError | TypeError):
        key = re.search(r"full_key: (\S+)", str(e))
        return f"{key.group(1)}: {cause}" if key else str(cause)
    return str(e) + data_hint(str(e))


def data_hint(message: str) -> str:
    """What to set when a missing file lies in the sample folder of an installed package (a wheel
    has no ``data/``: :func:`fusionnet.config.shared_data_dir`)."""
    where = str(config.shared_data_dir())
    if config.SOURCE_TREE or os.environ.get("FUSIONNET_DATA") or where not in message:
        return ""
    return f" (the samples are not in {where}: set FUSIONNET_DATA to the data/ folder of a fusionnet checkout)"


def _tidy(cleanup: Callable | None) -> None:
    if cleanup is not None:
        try:
            cleanup()
        except OSError:
            pass


def _suggest(word: str, options) -> str:
    close = difflib.get_close_matches(word, [str(o) for o in options], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _first_missing(base, key: str) -> str | None:
    """``<path>: no such setting (did you mean ...)`` for the first segment of the dotted ``key``
    that ``base`` does not have (None when every segment is there or a value is reached first)."""
    from omegaconf import OmegaConf

    node, parts = base, key.split(".")
    for i, part in enumerate(parts):
        if not OmegaConf.is_dict(node):
            return None
        if part not in node:
            groups = [p.name for p in CONFIG_DIR.iterdir() if p.is_dir()] if i == 0 else []
            return f"{'.'.join(parts[: i + 1])}: no such setting{_suggest(part, list(node.keys()) + groups)}"
        node = node[part]
    return None


def override_error(config_name: str, overrides: list[str], composed: list | None = None) -> str | None:
    """What is wrong with the command line's overrides of ``configs/<config_name>.yaml``, in one line
    with a "did you mean" where a key or option is misspelt, or None when they compose: checked before
    any work starts (a value of the wrong type for a number or flag is caught here, not 50 s later).
    ``composed``: a list the composed configuration is appended to when the overrides compose."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    plain = [o for o in overrides if not o.startswith("hydra.") and not o.startswith("+hydra")]

    def group_of(o: str) -> str | None:
        key, _, value = o.lstrip("+~").partition("=")
        group = key.split("@")[0]
        return group if value and (CONFIG_DIR / group).is_dir() else None

    groups = [o for o in plain if group_of(o)]
    for o in groups:  # a group choice: every option it names must exist (nested groups too)
        key, _, value = o.lstrip("+~").partition("=")
        known = group_options(group_of(o) or "")
        for item in (i.strip() for i in value.strip("[]").split(",")):
            if item and item != "null" and item not in known:
                return f"{key}: no option {item!r}; known: {known}{_suggest(item, known)}"
    GlobalHydra.instance().clear()
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        try:  # the settings as the chosen options define them (densifier=gp brings densifier.*)
            base = compose(config_name, overrides=groups)
        except Exception:  # noqa: BLE001 - the full composition below names the problem
            base = compose(config_name)
        try:
            full = compose(config_name, overrides=plain)
            if composed is not None:
                composed.append(full)
        except Exception as e:  # noqa: BLE001 - Hydra / OmegaConf raise many kinds; each becomes one line
            msg = " ".join(str(e).split("\n")[0].split())
            for o in plain:
                if group_of(o) or o.startswith("+"):
                    continue
                missing = _first_missing(base, o.lstrip("~").partition("=")[0])
                if missing is not None:
                    return missing
            return msg
        for o in plain:
            key, _, value = o.partition("=")
            if not value or key.startswith(("+", "~")) or group_of(o):
                continue
            old = OmegaConf.select(base, key, throw_on_missing=False)
            if isinstance(old, bool) and value.lower() not in ("true", "false"):
                return f"{key} must be true or false (default {old}), got {value!r}"
            if isinstance(old, int | float) and not isinstance(old, bool) and value.lower() != "null":
                try:
                    float(value)
                except ValueError:
                    return f"{key} must be a number (default {old}), got {value!r}"
    return None


def check_command_line(prog: str, config_name: str, argv: list[str], checks=()) -> None:
    """Exit 2 with one line when the overrides in ``argv`` do not compose (see :func:`override_error`)
    or a check of ``checks`` refuses the composed configuration (each ``check(cfg)`` raises a user
    error: the command's own settings, refused before Hydra composes again); multirun sweeps, Hydra's
    own flags and ``HYDRA_FULL_ERROR=1`` runs are left to Hydra."""
    if os.environ.get("HYDRA_FULL_ERROR") == "1":
        return
    if any(a.startswith("-") for a in argv) or any("," in a.partition("=")[2] and "[" not in a for a in argv):
        return
    composed: list = []
    err = override_error(config_name, [a for a in argv if "=" in a], composed)
    if not err and composed:
        try:
            for check in checks:
                check(composed[0])
        except USER_ERRORS as e:
            err = user_message(e)
    if err:
        print(f"{prog}: error: {' '.join(err.split())}", file=sys.stderr)
        sys.exit(2)
