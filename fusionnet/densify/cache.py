"""On-disk cache of slow densifiers' outputs across runs (the evaluation's ``eval.cache_densified``
and the learned heads' inputs, :class:`CachedDensifier`).

A cached output is keyed by the densifier (classes, plain attributes of it and its submodules, the
source of their packages, parameters and buffers) and the frame's grey image and sparse depth, so any change of code,
configuration or input gives a new key. Results do not depend on the thread count (see
``fusionnet.threads``), which is what makes reusing them sound. The stored time is the one
measured when the output was computed, so the tables report the method's speed, not the load's.
"""

from __future__ import annotations

import hashlib
import inspect
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from fusionnet.data.budget import image_bytes, load_npz
from fusionnet.data.partials import write_npz_atomic
from fusionnet.densify.contract import Densified, checked_output, noise_variance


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

    def key_of(self, name: str, module, grey: torch.Tensor, sparse: torch.Tensor) -> str:
        """The key of ``module``'s output on one (H, W) grey image and sparse depth map."""
        # computed per call (~0.3 ms): a memo keyed by id() could hand a new module a dead one's print
        fp = densifier_fingerprint(module)
        h = hashlib.sha1(f"{name}:{fp}".encode())
        for t in (grey, sparse):
            h.update(str(tuple(t.shape)).encode())
            h.update(t.detach().cpu().contiguous().numpy().tobytes())
        return h.hexdigest()[:24]

    def path(self, name: str, key: str) -> Path:
        return self.root / name / f"{key}.npz"

    def get(self, name: str, key: str) -> Densified | None:
        """The kept output (depth, variance, noise_var, ms), or None (absent or unreadable: recomputed)."""
        p = self.path(name, key)
        if name not in self.names or not p.is_file():
            return None
        try:
            z = load_npz(p, image_bytes(), ("depth", "variance", "has_variance", "noise_var", "ms"))
            var = torch.from_numpy(z["variance"]) if bool(z["has_variance"]) else None
            return Densified(torch.from_numpy(z["depth"]), var, float(z["noise_var"]), ms=float(z["ms"]))
        except Exception:  # noqa: BLE001 - a damaged cache entry is recomputed, never fatal
            return None

    def put(self, name: str, key: str, out: Densified) -> None:
        if name not in self.names:
            return
        p = self.path(name, key)
        var = np.zeros(0, np.float32) if out.variance is None else out.variance.detach().cpu().numpy()
        write_npz_atomic(p, depth=out.depth.detach().cpu().numpy(), variance=var,
                         has_variance=out.variance is not None, noise_var=out.noise_var, ms=out.ms)  # fmt: skip


def predictive_noise(module, like: torch.Tensor) -> torch.Tensor:
    """The variance a densifier says to add to its output variance for a measurement's predictive
    variance (``predictive_noise_var``; 0 for methods that do not say)."""
    return torch.as_tensor(noise_variance(module), dtype=like.dtype, device=like.device)


def run_densifier(
    module, grey: torch.Tensor, sparse: torch.Tensor, cache: DensifiedCache | None = None, name: str = ""
) -> Densified:
    """The output (H, W; ``ms`` timed) of ``module`` on one (H, W) grey image and sparse map, checked
    (:func:`~fusionnet.densify.contract.checked_output`): loaded from ``cache`` when it keeps ``name``
    and holds the output, else computed (inference mode, timed) and kept there."""
    key = cache.key_of(name, module, grey, sparse) if cache is not None and name in cache.names else None
    if key is not None and (hit := cache.get(name, key)) is not None:
        return hit
    t0 = time.perf_counter()
    with torch.inference_mode():
        out = module(grey[None, None], sparse[None, None])
    ms = (time.perf_counter() - t0) * 1e3
    d, v = checked_output(module, out, sparse[None, None])
    res = Densified(d[0, 0], None if v is None else v[0, 0], float(predictive_noise(module, d)), ms=ms)
    if key is not None:
        cache.put(name, key, res)
    return res


class CachedDensifier(nn.Module):
    """``module`` (``forward(grey, sparse) -> (depth, variance | None)``) whose outputs are kept in
    ``root/<name>/`` across runs, frame by frame, under the keys of :class:`DensifiedCache` (code,
    settings and input): the learned heads' training and validation frames are densified once, not
    at every ``fusionnet-train``. Outputs are bit-identical to the module's called frame by frame in
    inference mode (densifiers do not depend on the thread count), on the input's device."""

    def __init__(self, module, root: str | Path, name: str):
        super().__init__()
        self.module, self.name = module, name
        self.cache = DensifiedCache(root, [name])

    def forward(self, grey: torch.Tensor, sparse: torch.Tensor):
        if grey.ndim != 4 or grey.shape[0] == 0:  # the module's own checks and errors
            return self.module(grey, sparse)
        outs = [self._one(grey[b : b + 1], sparse[b : b + 1]) for b in range(grey.shape[0])]
        depth = torch.cat([d for d, _ in outs])
        if any(v is None for _, v in outs):
            return depth, None
        return depth, torch.cat([v for _, v in outs])

    def _one(self, grey: torch.Tensor, sparse: torch.Tensor):
        out = run_densifier(self.module, grey[0, 0], sparse[0, 0], self.cache, self.name)
        d, v = out.depth, out.variance
        return d[None, None].to(grey), None if v is None else v[None, None].to(grey)
