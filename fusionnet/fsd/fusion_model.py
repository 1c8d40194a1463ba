"""Probabilistic fusion (SPEC §4 item 10): per pixel, a log-odds sum of calibrated sources.

The sources (:mod:`fusionnet.fsd.online`): the LiDAR memory's occupancy log-odds at the pixel's
floor cell (the current sweep by beam coverage, earlier sweeps by age), the self-supervised image
detector's online-calibrated ``logit P(free)`` (its reliability is the slope of that calibration),
and the depth rule ``logit P(|h| < tau)`` under the densifier's predictive variance. They are not
independent (the depth comes from the same LiDAR), so they are not simply added: each zone (blind
spot, beams, beyond) has its own weight per source and bias, fitted by logistic regression on
the training renderings (:func:`fusionnet.train.fusion.fit_fusion`), which also calibrates the sum.
Test frames are never used. A pixel whose ray does not meet the floor is not free.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from fusionnet.fsd.depth_rules import free_probability
from fusionnet.fsd.selfsup import newton_logistic
from fusionnet.geometry.camera import CameraModel

SOURCES = ("memory", "image", "depth", "image_memory")
ZONES = ("blind_spot", "beams", "beyond")
LOGIT_CLAMP = 6.0
SHIPPED = Path(__file__).resolve().parent / "weights"
"""The fusion weights shipped in the package (``fusion_{calibrated,safe}.json``, fitted on the built-in
scenarios' training rendering by ``scripts/export_weights.py``; each records the key of its fit)."""


def depth_logit(
    depth: torch.Tensor,
    variance: torch.Tensor | None,
    noise_var: float,
    camera: CameraModel,
    h_c: float,
    tau: float,
    extrinsics=None,
) -> torch.Tensor:
    """``logit P(|h| < tau)`` (H, W), clamped to +-6; 0 where the depth is invalid. Without a variance
    the rule is hard (+-6). ``extrinsics``: the floor's normal in the camera (a level camera if None)."""
    if variance is None:
        p = free_probability(depth, torch.full_like(depth, 1e-8), camera, h_c, tau, extrinsics)
    else:
        p = free_probability(depth, variance + noise_var, camera, h_c, tau, extrinsics)
    lo = torch.logit(p.clamp(1e-6, 1 - 1e-6)).clamp(-LOGIT_CLAMP, LOGIT_CLAMP)
    return torch.where((depth > 0) & torch.isfinite(depth), lo, torch.zeros_like(lo))


TERMS = ("bias", *(f"{s}{sign}" for s in SOURCES for sign in ("+", "-")), "image- x memory free")
"""Per zone: a bias, each source's positive and negative part (its own slope each way: a detector
that is sure of "free" need not be as sure of "occupied"), and the image's "occupied" where the
memory says free (the LiDAR's free evidence is blind to obstacles lower than its beams' pass)."""


def design(sources: dict[str, torch.Tensor], zone: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Rows (N, Z * T) of the floor pixels (``zone >= 0``) and their flat pixel indices (N,): per
    zone a block of :data:`TERMS` (``[1, max(memory, 0), min(memory, 0), ...]``), zeros in the other
    zones' blocks."""
    missing = [s for s in SOURCES if s not in sources]
    if missing:
        raise ValueError(f"fusion sources missing: {missing}")
    z = zone.reshape(-1).long()
    idx = torch.nonzero(z >= 0).squeeze(1)
    cols = [torch.ones(idx.numel(), device=zone.device)]
    for s in SOURCES:
        v = sources[s].reshape(-1)[idx].float()
        cols += [v.clamp_min(0), v.clamp_max(0)]
    cols.append(cols[4] * (sources["memory"].reshape(-1)[idx] < 0).float())
    feats = torch.stack(cols, 1)
    x = torch.zeros(idx.numel(), len(ZONES), feats.shape[1], dtype=torch.float32, device=zone.device)
    x[torch.arange(idx.numel(), device=zone.device), z[idx]] = feats
    return x.reshape(idx.numel(), -1), idx


class FusionModel:
    """Per-zone weights (Z, T) of the fused ``logit P(free)`` (:data:`TERMS`)."""

    def __init__(self, weights: torch.Tensor):
        w = torch.as_tensor(weights, dtype=torch.float64)
        if w.shape != (len(ZONES), len(TERMS)) or not bool(torch.isfinite(w).all()):
            raise ValueError(f"fusion weights must be a finite {len(ZONES)}x{len(TERMS)} array, got {tuple(w.shape)}")
        self.weights = w
        self.info: dict = {}

    def probability(self, sources: dict[str, torch.Tensor], zone: torch.Tensor) -> torch.Tensor:
        """Fused ``P(free)`` (H, W); 0 off the floor."""
        x, idx = design(sources, zone)
        out = torch.zeros(zone.numel(), dtype=torch.float32, device=zone.device)
        out[idx] = torch.sigmoid(x.double() @ self.weights.reshape(-1).to(x.device)).float()
        return out.view(zone.shape)

    @classmethod
    def fit(
        cls, x: torch.Tensor, y: torch.Tensor, weight: torch.Tensor | None = None, ridge: float = 1e-4
    ) -> FusionModel:
        """(Weighted) logistic regression of labels (N,) on design rows (N, Z * T) (:func:`design`)."""
        if x.shape[0] != y.shape[0] or x.shape[0] == 0:
            raise ValueError(
                f"fusion fit needs matching, non-empty rows and labels: {tuple(x.shape)}, {tuple(y.shape)}"
            )
        w = newton_logistic(x, y, None, ridge, 12, weight)
        return cls(w.reshape(len(ZONES), -1))

    def to_dict(self) -> dict:
        return {"sources": list(SOURCES), "zones": list(ZONES), "terms": list(TERMS), "weights": self.weights.tolist(),
                "fit": self.info}  # fmt: skip

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1))

    @classmethod
    def load(cls, path: str | Path) -> FusionModel:
        path = Path(path)
        try:
            d = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise ValueError(f"{path}: not a fusion model ({type(e).__name__}: {e})") from None
        if isinstance(d, dict) and d.get("zones") == ["blind_spot", "band", "beyond"]:
            raise ValueError(f"{path}: its zone 'band' is called 'beams' now: rename it in the file's zones")
        if not isinstance(d, dict) or d.get("terms") != list(TERMS) or d.get("zones") != list(ZONES):
            raise ValueError(f"{path}: fusion model for other sources / zones (need {list(SOURCES)}, {list(ZONES)})")
        try:
            w = torch.tensor(d["weights"], dtype=torch.float64)
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"{path}: bad fusion weights ({e})") from None
        m = cls(w)
        m.info = d.get("fit") if isinstance(d.get("fit"), dict) else {}
        return m

    def describe(self) -> str:
        """The weights as a line per zone (for logs)."""
        return "; ".join(
            f"{z}: " + ", ".join(f"{n} {v:+.2f}" for n, v in zip(TERMS, row, strict=True))
            for z, row in zip(ZONES, self.weights.tolist(), strict=True)
        ) + (f" (fit: {self.info})" if self.info else "")


FUSIONS = ("calibrated", "safe")
"""The shipped fusion weights' names."""


def shipped_fusion(name: str = "calibrated", prefix: str = "") -> FusionModel:
    """The shipped fusion weights: ``calibrated`` (P(free) as fitted) or ``safe`` (hazard pixels
    weighted up until at most 5 % of them were called free on the training rendering); ``prefix``
    ``fast_``: those fitted for the ``fast`` preset (:func:`fusionnet.pipeline.preset`)."""
    if name not in FUSIONS:
        raise ValueError(f"unknown fusion {name!r}; shipped: {list(FUSIONS)}")
    return FusionModel.load(SHIPPED / f"fusion_{prefix}{name}.json")
