"""``fusionnet-eval``: the evaluation task of the chosen data config (default: every method on the six
scenarios, paper Table 1 and more); writes ``results.json``, ``results.md`` and ``figures/``."""

from __future__ import annotations

from pathlib import Path

from fusionnet.cli.errors import require_sequence_folder
from fusionnet.cli.hydra_command import hydra_command


def job(cfg, out_dir: str):
    from fusionnet.cli.evaluate import evaluate

    return evaluate(cfg, out_dir)


def data_found(cfg) -> None:
    """A sequence folder (``data.path``) or a recording's root (``data.reader.root``) that is not
    there: one line before anything is built."""
    data = cfg.data
    if data.get("path") is not None:
        require_sequence_folder(str(data.path))
    root = data.reader.get("root") if data.get("reader") is not None else None
    if root is not None and not Path(str(root)).exists():
        raise FileNotFoundError(f"data.reader.root: not found: {root}")


main = hydra_command("fusionnet-eval", "eval", job, lightning_banners=False, remove_unfinished=True, check=data_found)

if __name__ == "__main__":
    main()
