"""The console scripts (``[project.scripts]``): each imports its command's module only inside a
guard, so Ctrl-C at any moment, even while torch or Hydra are still being imported, is one line
(``<prog>: interrupted``) and exit status 130, never a traceback. The commands themselves report
Ctrl-C the same way once they run (:func:`fusionnet.cli.errors.run_reporting_user_errors`)."""

from __future__ import annotations

import importlib
import sys

COMMANDS = {
    "fusionnet-project": "project", "fusionnet-simulate": "simulate", "fusionnet-eval": "eval",
    "fusionnet-train": "train", "fusionnet-import": "importer", "fusionnet-densify": "densify",
    "fusionnet-calib": "calib", "fusionnet-run": "run", "fusionnet-view": "view", "fusionnet-fit": "fit",
    "fusionnet-report": "report",
}  # fmt: skip


def launch(prog: str) -> None:
    """Run ``prog``'s ``main()`` (module :data:`COMMANDS`); Ctrl-C is one line, exit 130."""
    try:
        main = importlib.import_module(f"fusionnet.cli.{COMMANDS[prog]}").main
        code = main()
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        sys.stderr.flush()
        raise SystemExit(130) from None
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
