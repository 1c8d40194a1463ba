"""Where the project, its configs, the sample data and the user's configs live; OmegaConf resolvers;
the options of a config group; building an object from a config node; the ``threads`` setting
(idle CPUs). The constructors' checks are :mod:`fusionnet.checks`."""

from __future__ import annotations

import os
import time
from pathlib import Path

from omegaconf import OmegaConf

SOURCE_ROOT = Path(__file__).resolve().parent.parent
SOURCE_TREE = (SOURCE_ROOT / "pyproject.toml").is_file() and (SOURCE_ROOT / "configs").is_dir()
"""True in a checkout (an editable install); False when installed from a wheel."""
PROJECT_ROOT = SOURCE_ROOT
CONFIG_DIR = SOURCE_ROOT / "configs" if SOURCE_TREE else Path(__file__).resolve().parent / "configs"
"""The Hydra configs: the checkout's ``configs/``, or the copy inside an installed wheel."""


def work_root() -> Path:
    """Where ``outputs/`` goes: ``$FUSIONNET_HOME`` if set, else the checkout (a source tree), else
    the current directory (an installed wheel)."""
    env = os.environ.get("FUSIONNET_HOME")
    if env:
        return Path(env)
    return SOURCE_ROOT if SOURCE_TREE else Path.cwd()


def shared_data_dir() -> Path:
    """``$FUSIONNET_DATA`` if set, else the samples shipped in the checkout (``<checkout>/data``; from a
    wheel, ``./data`` of the current folder: set ``FUSIONNET_DATA`` to a checkout's ``data/``)."""
    env = os.environ.get("FUSIONNET_DATA")
    if env:
        return Path(env)
    return SOURCE_ROOT / "data" if SOURCE_TREE else Path.cwd() / "data"  # a wheel: set FUSIONNET_DATA


def register_resolvers() -> None:
    """``${fusionnet.root:}`` (:func:`work_root`) and ``${fusionnet.data:}`` for the Hydra configs."""
    if not OmegaConf.has_resolver("fusionnet.root"):
        OmegaConf.register_new_resolver("fusionnet.root", lambda: str(work_root()))
    if not OmegaConf.has_resolver("fusionnet.data"):
        OmegaConf.register_new_resolver("fusionnet.data", lambda: str(shared_data_dir()))


register_resolvers()


def online_defaults() -> dict:
    """The online settings of ``configs/ogm/default.yaml`` (``online``, interpolations resolved):
    the defaults :class:`fusionnet.Pipeline` runs with, read from the one place they are written."""
    ogm = OmegaConf.load(CONFIG_DIR / "ogm" / "default.yaml")
    node = OmegaConf.create({"ogm": ogm})
    return OmegaConf.to_container(node.ogm.online, resolve=True)  # type: ignore[return-value]


def group_options(group: str) -> list[str]:
    """The option names of a config group (``configs/<group>/*.yaml``)."""
    return sorted(p.stem for p in (CONFIG_DIR / group).glob("*.yaml"))


def build(node, what: str):
    """``instantiate(node)`` with a setting's mistake as one ``ValueError`` naming ``what`` (the
    constructor's own ValueError, or the TypeError of an argument it does not take), not Hydra's
    wrapper of it; other failures pass through."""
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate

    try:
        return instantiate(node)
    except InstantiationException as e:
        cause = e.__cause__
        if isinstance(cause, ValueError):
            raise ValueError(str(cause)) from None
        if isinstance(cause, TypeError):
            raise ValueError(f"{what} ({node.get('_target_')}): {cause}") from None
        raise


def user_config_dir() -> Path:
    """Configs a user's tools write (``fusionnet-fit name=``): ``$FUSIONNET_HOME/configs`` if set,
    else ``<work root>/user_configs``."""
    env = os.environ.get("FUSIONNET_HOME")
    return Path(env) / "configs" if env else work_root() / "user_configs"


def usable_cpus() -> int:
    """CPUs this process may run on: its affinity mask, capped by a cgroup v2 CPU quota."""
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    try:
        quota, period = Path("/sys/fs/cgroup/cpu.max").read_text().split()[:2]
        if quota != "max":
            n = min(n, max(1, int(float(quota) / float(period))))
    except (OSError, ValueError):
        pass
    return max(1, n)


def busy_cpus(sample_s: float = 0.1) -> float:
    """How many CPUs other processes keep busy, sampled from ``/proc/stat`` over ``sample_s``
    (0 where ``/proc/stat`` is unreadable)."""

    def read():
        fields = [float(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
        idle = fields[3] + (fields[4] if len(fields) > 4 else 0.0)  # idle + iowait
        return sum(fields), idle

    try:
        t0, i0 = read()
        time.sleep(sample_s)
        t1, i1 = read()
    except (OSError, ValueError, IndexError):
        return 0.0
    total = t1 - t0
    return 0.0 if total <= 0 else (1.0 - (i1 - i0) / total) * (os.cpu_count() or 1)


def resolve_threads(value) -> int:
    """The torch thread count of a ``threads`` setting: a positive integer, or ``auto``: the usable
    CPUs minus those other processes keep busy right now (at least 1). Threads beyond the idle cores
    wait on descheduled workers: beside one busy process, 2 threads on 2 cores made the GP 5.7x
    slower, 1 thread 1.4x (``scripts/bench_shared_cpu.py``)."""
    if value == "auto" or value is None:
        n = usable_cpus()
        return max(1, round(n - busy_cpus()))
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"threads must be a positive integer or 'auto', got {value!r}")
    return value
