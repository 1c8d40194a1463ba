"""Ctrl-C that a library swallowed: the command's SIGINT handler (:mod:`fusionnet.cli.entry`) calls
:func:`request_stop`, and every step of a long loop (:func:`fusionnet.progress.track`, the Lightning
loops' batches) calls :func:`stop_if_requested`, so the command still stops at its next step (a
``KeyboardInterrupt`` caught inside an import let a training run to its end). Standard library only:
the entry points import it before anything else."""

from __future__ import annotations

import threading

_STOP = threading.Event()


def request_stop() -> None:
    """Ctrl-C reached the command: the next step stops it."""
    _STOP.set()


def stop_if_requested() -> None:
    """``KeyboardInterrupt`` where :func:`request_stop` was called."""
    if _STOP.is_set():
        raise KeyboardInterrupt


def clear() -> None:
    """Forget a request (a new command in the same process, or a test)."""
    _STOP.clear()
