"""The console scripts (``[project.scripts]``): each imports its command's module only inside a
guard, so Ctrl-C at any moment, even while torch or Hydra are still being imported, is one line
(``<prog>: interrupted``) and exit status 130, never a traceback. The commands themselves report
Ctrl-C the same way once they run (:func:`fusionnet.cli.errors.run_reporting_user_errors`)."""

from __future__ import annotations

import importlib
import os
import signal
import sys

from fusionnet.interrupt import clear as clear_stop
from fusionnet.interrupt import request_stop

COMMANDS = {
    "fusionnet-project": "project", "fusionnet-simulate": "simulate", "fusionnet-eval": "eval",
    "fusionnet-train": "train", "fusionnet-import": "importer", "fusionnet-densify": "densify",
    "fusionnet-calib": "calib", "fusionnet-run": "run", "fusionnet-view": "view", "fusionnet-fit": "fit",
    "fusionnet-report": "report",
}  # fmt: skip


class _Launched:
    """The command launched in this process and whether Ctrl-C reached its work."""

    prog = "fusionnet"
    interrupted = False


def _stop_at_once(signum, frame) -> None:
    """SIGINT before a command's own work begins (imports, Hydra composing the config): nothing to
    tidy yet, and a ``KeyboardInterrupt`` raised inside OmegaConf can surface as an unrelated error
    from a ``finally`` block, so exit here."""
    print(f"{_Launched.prog}: interrupted", file=sys.stderr)
    sys.stderr.flush()
    os._exit(130)


def _raise_interrupt(signum, frame) -> None:
    _Launched.interrupted = True
    request_stop()  # where a library swallows the KeyboardInterrupt, the next step of a loop stops
    raise KeyboardInterrupt


def interrupted() -> bool:
    """Whether Ctrl-C reached this command since its work began. An error raised after that is its
    consequence (a ``KeyboardInterrupt`` inside an import can leave a module half set up and surface
    as a ``RecursionError``), so the command reports it as an interrupt."""
    return _Launched.interrupted


def work_begins() -> None:
    """From here Ctrl-C raises ``KeyboardInterrupt``, so the command can tidy up
    (:func:`fusionnet.cli.errors.run_reporting_user_errors` calls this)."""
    try:
        if signal.getsignal(signal.SIGINT) is _stop_at_once:
            signal.signal(signal.SIGINT, _raise_interrupt)
    except ValueError:  # not the main thread: nothing was installed there
        pass


def launch(prog: str) -> None:
    """Run ``prog``'s ``main()`` (module :data:`COMMANDS`); Ctrl-C is one line, exit 130."""
    _Launched.prog, _Launched.interrupted = prog, False
    clear_stop()
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # SIG_IGN (nohup, `&`) stays
        signal.signal(signal.SIGINT, _stop_at_once)
    try:
        main = importlib.import_module(f"fusionnet.cli.{COMMANDS[prog]}").main
        code = main()
    except SystemExit:
        raise
    except BrokenPipeError:  # `fusionnet-x --help | head`: the reader left; no traceback about it
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        raise SystemExit(141) from None
    except BaseException as e:
        if not (isinstance(e, KeyboardInterrupt) or interrupted()):
            raise
        print(f"{prog}: interrupted", file=sys.stderr)
        sys.stderr.flush()
        raise SystemExit(130) from None
    if interrupted():  # a library swallowed the KeyboardInterrupt: the shell still learns of Ctrl-C
        print(f"{prog}: interrupted", file=sys.stderr)
        raise SystemExit(130)
    raise SystemExit(code if isinstance(code, int) else 0)


def _command(prog: str):
    def entry() -> None:
        launch(prog)

    entry.__name__ = entry.__qualname__ = prog.removeprefix("fusionnet-")
    entry.__doc__ = f"The ``{prog}`` console script."
    return entry


project = _command("fusionnet-project")
simulate = _command("fusionnet-simulate")
evaluate = _command("fusionnet-eval")
train = _command("fusionnet-train")
importer = _command("fusionnet-import")
densify = _command("fusionnet-densify")
calib = _command("fusionnet-calib")
run = _command("fusionnet-run")
view = _command("fusionnet-view")
fit = _command("fusionnet-fit")
report = _command("fusionnet-report")
