"""Loading a learned free-space head (SPEC §4 item 7) from its checkpoint. Training one with Lightning
on the scenario DataModule from the configuration: :mod:`fusionnet.cli.training`."""

from __future__ import annotations

from pathlib import Path

from fusionnet.fsd.head import FSDModule


def load_head(path: str | Path) -> FSDModule:
    """A head checkpoint loaded with ``weights_only=True`` (a checkpoint file cannot run code)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"head checkpoint not found: {path}")
    try:
        module = FSDModule.load_from_checkpoint(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises UnpicklingError / RuntimeError / KeyError for foreign files
        first = (str(e).strip().splitlines() or [""])[0]
        raise ValueError(f"{path}: not a loadable FSDModule checkpoint ({type(e).__name__}: {first})") from None
    return module.eval()
