"""Lightning's advertising and its dependencies' deprecation notices kept out of the commands'
output (a user reads the progress and the results, not tips about cloud loggers)."""

from __future__ import annotations

import logging
import warnings

TIP_PREFIX = "💡 Tip:"
DEPRECATED = r".*isinstance\(treespec, LeafSpec\)` is deprecated"  # torch's notice about Lightning's own code


class _NoTips(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        msg = str(record.getMessage())
        return not msg.startswith(TIP_PREFIX) and "Detected KeyboardInterrupt" not in msg


def interruptible(trainer, call, *args, **kwargs):
    """``call(*args, **kwargs)`` (a Lightning ``trainer.fit`` / ``predict``), with Ctrl-C left a
    KeyboardInterrupt: Lightning catches it, ignores SIGINT from then on and calls ``sys.exit(1)``,
    so the command's own one-line report and exit 130 would never run."""
    import signal

    handler = signal.getsignal(signal.SIGINT)  # the command's (fusionnet.cli.entry), put back after
    try:
        return call(*args, **kwargs)
    except SystemExit:
        if getattr(trainer, "interrupted", False):
            signal.signal(signal.SIGINT, handler if callable(handler) else signal.default_int_handler)
            raise KeyboardInterrupt from None
        raise


def quiet_lightning(banners: bool = True) -> None:
    """Drop Lightning's tips and the deprecation notice its tree code triggers; ``banners=False``
    also drops its per-fit banners (INFO: accelerators found, the model summary) and its warnings."""
    import lightning  # noqa: F401  (import first: it sets its own log levels on import)

    for name in ("lightning", "lightning.pytorch", "lightning.fabric", "lightning.pytorch.utilities.rank_zero"):
        log = logging.getLogger(name)
        if not any(isinstance(f, _NoTips) for f in log.filters):
            log.addFilter(_NoTips())
        for handler in log.handlers:
            if not any(isinstance(f, _NoTips) for f in handler.filters):
                handler.addFilter(_NoTips())
        if not banners:
            log.setLevel(logging.WARNING)
    warnings.filterwarnings("ignore", message=DEPRECATED)
    if not banners:
        warnings.filterwarnings("ignore", module="lightning")
