"""On-disk cache of slow densifiers' outputs across evaluation runs.

A cached output is keyed by the densifier (classes, plain attributes of it and its submodules, the
source of their packages, parameters and buffers) and the frame's grey image and sparse depth, so any change of code,
configuration or input gives a new key. Results do not depend on the thread count (see
``fusionnet.densify.threads``), which is what makes reusing them sound. The stored time is the one
measured when the output was computed, so the tables report the method's speed, not the load's.
"""

from __future__ import annotations

import hashlib
import inspect
import os
from pathlib import Path

import numpy as np
import torch

from fusionnet.data.frame import Frame


def densifier_fingerprint(module) -> str:
    """A hash of what determines a densifier's output besides its input: for the module and every
    submodule (a GP's fill prior, its kernel) the class and plain attributes, the parameters and
    buffers, and the source of every file of the packages their classes live in (a change in a
    helper module, such as ``densify/dct.py`` under ``DCTDensifier``, is a change too)."""
    h = hashlib.sha1()
    mods = dict(module.named_modules()) if isinstance(module, torch.nn.Module) else {"": module}
    folders: set[Path] = set()
    for name, m in mods.items():
        h.update(f"{name}:{type(m).__module__}.{type(m).__qualname__}".encode())
        plain = {k: v for k, v in sorted(vars(m).items()) if isinstance(v, int | float | str | bool | type(None))}
        h.update(repr(plain).encode())
        try:
            folders.add(Path(inspect.getfile(type(m))).parent)
        except (TypeError, OSError):
            pass
    for folder in sorted(folders):
        for src in sorted(folder.glob("*.py")):
            h.update(src.name.encode())
            h.update(src.read_bytes())
    if isinstance(module, torch.nn.Module):
        for name, t in sorted(module.state_dict().items()):
            h.update(name.encode())
            h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


class DensifiedCache:
    """``get`` / ``put`` densifier outputs under ``root/<name>/<key>.npz`` for the named densifiers."""

    def __init__(self, root: str | Path, names):
        self.root = Path(root)
        self.names = set(names or ())

    def key(self, name: str, module, frame: Frame) -> str:
        # computed per call (~0.3 ms): a memo keyed by id() could hand a new module a dead one's print
        fp = densifier_fingerprint(module)
        h = hashlib.sha1(f"{name}:{fp}".encode())
        for t in (frame.grey, frame.sparse):
            h.update(str(tuple(t.shape)).encode())
            h.update(t.detach().cpu().contiguous().numpy().tobytes())
        return h.hexdigest()[:24]

    def path(self, name: str, key: str) -> Path:
        return self.root / name / f"{key}.npz"

    def get(self, name: str, key: str):
        """``(depth, variance | None, noise_var, ms)`` or None (absent or unreadable: recomputed)."""
        p = self.path(name, key)
        if name not in self.names or not p.is_file():
            return None
        try:
            with np.load(p, allow_pickle=False) as z:
                var = torch.from_numpy(z["variance"]) if bool(z["has_variance"]) else None
                return torch.from_numpy(z["depth"]), var, float(z["noise_var"]), float(z["ms"])
        except Exception:  # noqa: BLE001 - a damaged cache entry is recomputed, never fatal
            return None

    def put(self, name: str, key: str, depth, variance, noise_var: float, ms: float) -> None:
        if name not in self.names:
            return
        p = self.path(name, key)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_name(f".{p.stem}.partial-{os.getpid()}.npz")
        var = np.zeros(0, np.float32) if variance is None else variance.cpu().numpy()
        np.savez(tmp, depth=depth.cpu().numpy(), variance=var, has_variance=variance is not None,
                 noise_var=noise_var, ms=ms)  # fmt: skip
        tmp.replace(p)
