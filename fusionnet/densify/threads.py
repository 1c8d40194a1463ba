"""Thread-count-independent CPU work.

Multi-threaded reductions (sums, matrix products) split their work by the thread count, so their
last bits change with it; iterative or ill-conditioned computations amplify that (CP's L-BFGS:
KITTI 000002 RMSE 11.68 vs 13.9 m with 1 and 2 threads; the GP's low-noise patch solves: 5 mm).
Here every piece of work runs on one intra-op thread, and independent pieces run side by side on a
pool, so the result is the same whatever ``torch.get_num_threads()`` is.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from typing import TypeVar

import torch

T = TypeVar("T")
A = TypeVar("A")


@contextmanager
def one_thread(device: torch.device):
    """Run the block's CPU ops on one intra-op thread (no-op for other devices)."""
    if device.type != "cpu":
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def map_deterministic(fn: Callable[[A], T], items: Iterable[A], device: torch.device) -> Iterator[T]:
    """``map(fn, items)`` with each call on one intra-op thread; on the CPU the calls run on a pool
    of ``torch.get_num_threads()`` workers (torch ops release the GIL), in order of ``items``."""
    workers = torch.get_num_threads() if device.type == "cpu" else 1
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


# a forked child (a DataLoader worker, a process pool) has no copy of the pool's threads: it must
# build its own, or its first map would wait forever
os.register_at_fork(after_in_child=_pool.cache_clear)
