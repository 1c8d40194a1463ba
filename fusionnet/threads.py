"""Thread-count-independent CPU work.

Multi-threaded reductions (sums, matrix products) split their work by the thread count, so their
last bits change with it; iterative or ill-conditioned computations amplify that (CP's L-BFGS:
KITTI 000002 RMSE 11.68 vs 13.9 m with 1 and 2 threads; the GP's low-noise patch solves: 5 mm).
Here every piece of work runs on one intra-op thread, and independent pieces run side by side on a
pool, so the result is the same whatever ``torch.get_num_threads()`` is.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import os
import sys
import threading
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from typing import TypeVar

import torch

T = TypeVar("T")
A = TypeVar("A")


_outer = threading.local()


def thread_budget() -> int:
    """The intra-op threads this thread had before the outermost enclosing :func:`one_thread` (the
    current count outside one): what :func:`map_deterministic` may spread independent work over."""
    n = getattr(_outer, "threads", None)
    return n if n is not None else torch.get_num_threads()


@contextmanager
def one_thread(device: torch.device):
    """Run the block's CPU ops on one intra-op thread (no-op for other devices)."""
    if device.type != "cpu":
        yield
        return
    before = torch.get_num_threads()
    outermost = getattr(_outer, "threads", None) is None
    if outermost:
        _outer.threads = before
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)
        if outermost:
            _outer.threads = None


def map_deterministic(fn: Callable[[A], T], items: Iterable[A], device: torch.device) -> Iterator[T]:
    """``map(fn, items)`` with each call on one intra-op thread; on the CPU the calls run on a pool
    of :func:`thread_budget` workers (torch ops release the GIL), in order of ``items``. Inside a
    :func:`one_thread` block the pool still has the threads the caller had before it."""
    workers = thread_budget() if device.type == "cpu" else 1
    with one_thread(device):
        if workers <= 1:
            yield from map(fn, items)
            return
        grad, inference = torch.is_grad_enabled(), torch.is_inference_mode_enabled()

        def run(i: A) -> T:  # a pool thread has its own grad mode and OpenMP thread count
            torch.set_num_threads(1)
            with torch.inference_mode(inference), torch.set_grad_enabled(grad):
                return fn(i)

        yield from _pool(workers).map(run, items)


@functools.lru_cache(maxsize=4)
def _pool(workers: int) -> ThreadPoolExecutor:
    """One pool per worker count, kept for the process (a new pool per call paid the threads' start
    on every frame: the second worker began its first chunk ~8 ms late on a 75 ms KITTI frame)."""
    return ThreadPoolExecutor(workers, thread_name_prefix="fusionnet-gp")


M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters (malloc.h)
KEEP_MMAP_THRESHOLD = 32 << 20  # glibc's largest allowed value on 64-bit
KEEP_TRIM_THRESHOLD = 256 << 20


def keep_freed_memory(enable: bool = True) -> bool:
    """Let glibc's malloc keep freed memory for reuse instead of handing it back to the kernel.

    With its defaults glibc returns the top of the heap to the kernel once more than twice the
    largest recently freed block is free there, and every large tensor allocated after that is
    fresh memory the kernel must fault in page by page on first write: on a KITTI frame the GP's
    temporaries took 1,000-4,400 minor page faults, and an element-wise pass over a 1.9 MB tensor
    cost ~0.7 ms instead of ~0.1 ms (``clamp_to_frame_range``: 4.7 vs 0.55 ms a call). This sets the
    mmap threshold to 32 MiB and the trim threshold to 256 MiB (``mallopt``), so temporaries reuse
    the process's own pages; the cost is that the process keeps up to its peak heap size. Process
    wide, so the command-line tools call it (config key ``keep_freed_memory``) and a library user
    may. Returns whether it was applied: False where ``enable`` is false, the environment sets
    ``FUSIONNET_KEEP_FREED_MEMORY=0``, or the C library is not glibc.

    Raises:
        TypeError: ``enable`` is not a bool (a config value such as ``"no"`` would read as true).
    """
    if not isinstance(enable, bool):
        raise TypeError(f"keep_freed_memory must be true or false, got {enable!r}")
    if not enable or os.environ.get("FUSIONNET_KEEP_FREED_MEMORY", "1") == "0" or not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.gnu_get_libc_version  # noqa: B018 - glibc only (musl has no mallopt thresholds)
    except (OSError, AttributeError):
        return False
    return bool(libc.mallopt(M_MMAP_THRESHOLD, KEEP_MMAP_THRESHOLD)) and bool(
        libc.mallopt(M_TRIM_THRESHOLD, KEEP_TRIM_THRESHOLD)
    )


# a forked child (a DataLoader worker, a process pool) has no copy of the pool's threads: it must
# build its own, or its first map would wait forever
os.register_at_fork(after_in_child=_pool.cache_clear)
