"""Progress of the long steps (evaluation frames, fusion fit, detector training, import, densify,
run, view, GP fit): a bar on a terminal, quiet when the output goes to a file or CI (as tqdm does).

``FUSIONNET_PROGRESS`` overrides that: ``lines`` prints one line per step at most every 5 s
(``<what>: 12/84 frames, 3.1 frames/s, about 23 s left``) to stderr wherever the output goes (a log
or a test), ``bar`` forces the bar, ``off`` silences both.

Every step is also where a Ctrl-C that a library swallowed takes effect: once the command's handler
has seen it (:func:`fusionnet.interrupt.request_stop`), the next step of :func:`track` or of a Lightning loop raises
``KeyboardInterrupt`` (a swallowed one let a training run to its end).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterable, Iterator
from typing import TypeVar

from tqdm import tqdm

from fusionnet.interrupt import stop_if_requested

T = TypeVar("T")


def _stoppable(items: Iterable[T]) -> Iterator[T]:
    for item in items:
        stop_if_requested()
        yield item


MODES = ("auto", "lines", "bar", "off")
INTERVAL = 5.0
"""Seconds between two progress lines (``lines`` mode); the last item always prints one."""


def mode() -> str:
    """``FUSIONNET_PROGRESS`` (default ``auto``: a bar on a terminal, nothing otherwise)."""
    m = os.environ.get("FUSIONNET_PROGRESS", "auto").strip().lower() or "auto"
    if m not in MODES:
        raise ValueError(f"FUSIONNET_PROGRESS must be one of {', '.join(MODES)}, got {m!r}")
    return m


class _Lines:
    """Prints ``<desc>: k/n units, rate, time left`` at most every :data:`INTERVAL` s and at the last."""

    def __init__(self, desc: str, unit: str):
        self.desc, self.unit = desc, unit
        self.t0 = self.last = time.perf_counter()

    def __call__(self, k: int, total: int | None) -> None:
        now = time.perf_counter()
        if now - self.last < INTERVAL and k != total:
            return
        rate = k / max(now - self.t0, 1e-9)
        left = f", about {(total - k) / rate:.0f} s left" if total else ""
        of = f"/{total}" if total else ""
        print(f"{self.desc}: {k}{of} {self.unit}s, {rate:.2f} {self.unit}s/s{left}", file=sys.stderr, flush=True)
        self.last = now


def _lines(items: Iterable[T], desc: str, total: int | None, unit: str) -> Iterator[T]:
    say = _Lines(desc, unit)
    for k, item in enumerate(items, 1):
        yield item
        say(k, total)


def track(
    items: Iterable[T], desc: str, total: int | None = None, unit: str = "frame", leave: bool = False
) -> Iterator[T]:
    """``items`` with progress (module doc); ``total`` defaults to ``len(items)`` where it has one."""
    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    m = mode()
    if m == "lines":
        return _lines(_stoppable(items), desc, total, unit)
    if m == "off":
        return _stoppable(items)
    bar = tqdm(items, desc=desc, total=total, unit=unit, leave=leave, disable=None if m == "auto" else False)
    return _stoppable(bar)


def lightning_callbacks(desc: str) -> list:
    """Lightning callbacks: one that stops at the next batch after a swallowed Ctrl-C
    (:func:`stop_if_requested`), and in ``lines`` mode one that prints progress (training epochs,
    prediction batches; in the other modes Lightning's own bar shows on a terminal)."""
    import lightning as L

    class Stop(L.Callback):
        def on_train_batch_start(self, *args, **kwargs):
            stop_if_requested()

        def on_validation_batch_start(self, *args, **kwargs):
            stop_if_requested()

        def on_predict_batch_start(self, *args, **kwargs):
            stop_if_requested()

    if mode() != "lines":
        return [Stop()]

    class Lines(L.Callback):
        def __init__(self):
            self.epochs, self.frames = _Lines(desc, "epoch"), _Lines(desc, "frame")

        def on_train_epoch_end(self, trainer, pl_module):
            self.epochs(trainer.current_epoch + 1, trainer.max_epochs)

        def on_predict_batch_end(self, trainer, pl_module, outputs, batch, batch_idx, dataloader_idx=0):
            total = trainer.num_predict_batches[dataloader_idx] if trainer.num_predict_batches else None
            self.frames(batch_idx + 1, total)

    return [Stop(), Lines()]
