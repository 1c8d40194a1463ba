"""The work of ``fusionnet-densify`` (:mod:`fusionnet.cli.densify`): every frame of a data config
densified into ``<out>/<frame>.npz`` (depth, variance), atomically and resumably."""

from __future__ import annotations

import hashlib
import re
from collections.abc import Callable
from pathlib import Path

import lightning as L
import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import Dataset

import fusionnet
from fusionnet.cli.quiet import interruptible
from fusionnet.config import build
from fusionnet.data.budget import load_npz
from fusionnet.data.frame import Frame
from fusionnet.data.partials import write_npz_atomic
from fusionnet.data.sequence import remove_stale
from fusionnet.progress import lightning_callbacks


def safe_name(name: str) -> str:
    """A frame name usable as a file name (path separators and odd characters become ``_``).

    Example:
        >>> safe_name("scenario1/003")
        'scenario1_003'
    """
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "frame"


class FrameInputs(Dataset):
    """(grey, sparse, name) of frames loaded one at a time by ``(name, loader)`` pairs (the name is
    None where only loading tells it, e.g. a reader that names its frames)."""

    def __init__(self, items: list[tuple[str | None, Callable[[], Frame]]]):
        self.items = items

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> dict:
        f = self.items[i][1]()
        return {"grey": f.grey[None], "sparse": f.sparse[None].float(), "name": safe_name(f.name)}


def _single(items: list[dict]) -> dict:
    return items[0]  # frames differ in size: one frame per batch


def densifier_hash(node: DictConfig) -> str:
    """What wrote a file: the densifier's resolved config and the fusionnet version, hashed."""
    text = OmegaConf.to_yaml(node, resolve=True, sort_keys=True) + fusionnet.__version__
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def input_hash(grey: torch.Tensor, sparse: torch.Tensor) -> str:
    h = hashlib.sha256()
    for t in (grey, sparse):
        h.update(str(tuple(t.shape)).encode())
        h.update(t.detach().float().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def provenance(path: Path) -> tuple[str, str] | None:
    """``(densifier, input)`` hashes a densified file records (None: absent, unreadable or older)."""
    try:
        z = load_npz(path, 1 << 16, ("densifier", "input"))
        return str(z["densifier"]), str(z["input"])
    except (ValueError, KeyError, OSError):
        return None


class DensifyWriter(L.LightningModule):
    """Wraps a densifier; ``predict_step`` densifies one frame and writes its file, unless the file
    there was written by the same densifier (``dhash``) from the same input."""

    def __init__(self, densifier, out_dir: str | Path, dhash: str = ""):
        super().__init__()
        self.densifier, self.out_dir, self.dhash = densifier, Path(out_dir), dhash

    def predict_step(self, batch, batch_idx):
        path = self.out_dir / f"{batch['name']}.npz"
        ihash = input_hash(batch["grey"], batch["sparse"])
        if path.is_file() and provenance(path) == (self.dhash, ihash):
            return None
        grey, sparse = batch["grey"][None].to(self.device), batch["sparse"][None].to(self.device)
        with torch.inference_mode():
            d, v = self.densifier(grey, sparse)
        depth = d[0, 0].float().cpu().numpy()
        var = np.full_like(depth, np.nan) if v is None else v[0, 0].float().cpu().numpy()
        write_npz_atomic(path, depth=depth, variance=var, densifier=np.str_(self.dhash), input=np.str_(ihash),
                         fusionnet=np.str_(fusionnet.__version__))  # fmt: skip
        return batch["name"]


def dataset_items(cfg: DictConfig) -> list[tuple[str | None, Callable[[], Frame]]]:
    """``(name, loader)`` of every frame of ``cfg.data`` (nothing is loaded yet): its ``source``
    (:mod:`fusionnet.data.sources`: a sequence folder, the scenarios' test rendering, a recording)."""
    if cfg.data.get("source") is None:
        raise ValueError(f"data={cfg.data.get('name', 'config')} names no frame source (data.source)")
    return build(cfg.data.source, "data.source").items()


def written_files(out: Path) -> list[Path]:
    """The finished ``.npz`` files in ``out``: not the hidden temporaries a writer renames into place
    (pathlib's ``*`` matches a leading dot: a temporary of another process, renamed between the
    listing and its ``stat``, failed a two-process run with "No such file or directory")."""
    return [p for p in out.glob("*.npz") if not p.name.startswith(".")]


def densify_dataset(cfg: DictConfig) -> dict:
    """Densify every frame of ``cfg.data`` with ``cfg.densifier`` into ``cfg.out``, loading frames one
    at a time; returns how many files were written and how many were there already."""
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    items = dataset_items(cfg)
    if not items:
        raise ValueError(f"no frames in data={cfg.data.get('name', 'config')}")
    named = [n for n, _ in items if n is not None]
    if len(set(named)) != len(named):
        raise ValueError("frame names are not unique; cannot name one file per frame")
    remove_stale(out)  # temporaries of killed runs
    before = {p.name: (p.stat().st_mtime_ns, provenance(p)) for p in written_files(out)}
    dhash = densifier_hash(cfg.densifier)
    loader = torch.utils.data.DataLoader(FrameInputs(items), batch_size=1, collate_fn=_single)
    trainer = instantiate(cfg.trainer, logger=False, enable_checkpointing=False, default_root_dir=str(out),
                          callbacks=lightning_callbacks("densify"))  # fmt: skip
    writer = DensifyWriter(instantiate(cfg.densifier), out, dhash)
    interruptible(trainer, trainer.predict, writer, loader, return_predictions=False)
    after = {p.name: (p.stat().st_mtime_ns, provenance(p)) for p in written_files(out)}
    written = sorted(after)
    changed = [n for n in written if before.get(n, (None,))[0] != after[n][0]]
    replaced = [n for n in changed if n in before]
    new = len(changed)
    note = (
        f" ({len(replaced)} of them replaced files written by another densifier or from other input)"
        if replaced
        else ""
    )
    print(
        f"fusionnet-densify: {new} frames densified{note}, {len(items) - new} already there; "
        f"{len(written)} files in {out}"
    )
    return {"densified": new, "replaced": len(replaced), "skipped": len(items) - new, "files": written}
