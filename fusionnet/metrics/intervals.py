"""Student-t predictive intervals fitted to standardised errors (a post-hoc interval calibration).

A densifier's variance ranks its errors (AUSE) but its Gaussian ±1σ / ±2σ intervals need not cover
68.3 % / 95.4 % of them: on real LiDAR the errors at a beam hold-out are heavy-tailed (a window that
straddles two surfaces puts a prediction on one of them), so no single Gaussian scale fits both
levels. :class:`StudentTIntervals` replaces the Gaussian by a Student-t predictive
``y ~ mean + scale * sd * T_dof`` (``sd`` the densifier's predictive standard deviation) whose two
numbers are fitted to the 68.27 % and 95.45 % quantiles of ``|z| = |y - mean| / sd`` on calibration
data (:meth:`StudentTIntervals.fit`; with lighter tails than a Gaussian's, a Gaussian of the 68.27 %
quantile). ``cov1`` / ``cov2`` of a calibrated method are then the coverages of its central 68.27 % /
95.45 % predictive intervals (the ±1σ / ±2σ intervals of a Gaussian), and its NLL the t's.

The calibration data must not be the scored data: :func:`leave_one_frame_out` fits each frame's
intervals on the *other* frames' scored returns (split conformal calibration across frames), as a
user calibrates a sensor on a few frames recorded with a denser LiDAR and deploys on new ones.

Example:
    >>> g = StudentTIntervals()  # scale 1, dof inf: the uncalibrated Gaussian
    >>> round(g.half_width(LEVEL1), 3), round(g.half_width(LEVEL2), 3)
    (1.0, 2.0)
    >>> round(StudentTIntervals(scale=1.0, dof=3.0).half_width(LEVEL2), 3)
    3.307
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import torch
from scipy import optimize
from scipy.special import stdtrit

LEVEL1 = math.erf(1 / math.sqrt(2))  # 0.6827: the Gaussian ±1σ interval's probability
LEVEL2 = math.erf(2 / math.sqrt(2))  # 0.9545: ±2σ
MIN_DOF = 0.2  # heavier tails than this are clamped (the quantile ratio of dof 0.2 is ~1e5)
MIN_POINTS = 20
REFERENCES = ("none", "inner_q68")


def t_quantile(p: float, dof: float) -> float:
    """The ``p`` quantile of a standard Student-t with ``dof`` degrees of freedom (inf: Gaussian)."""
    return float(stdtrit(dof, p))


def _half(level: float, dof: float) -> float:
    """Half-width of the central ``level`` interval of a standard t."""
    return t_quantile(0.5 + 0.5 * level, dof)


@dataclass(frozen=True)
class StudentTIntervals:
    """A Student-t predictive ``mean + scale * sd * T_dof`` around a densifier's (mean, variance).

    Args:
        scale: factor on the predictive standard deviation (> 0).
        dof: degrees of freedom (>= ``MIN_DOF``; ``math.inf`` is a Gaussian of standard deviation
            ``scale * sd``, so ``StudentTIntervals(1, inf)`` is the uncalibrated Gaussian).
        reference: what ``sd`` is in units of: ``none`` (the densifier's predictive sd) or
            ``inner_q68`` (that sd times the frame's own input-only reference scale,
            :func:`fusionnet.eval.holdout.inner.input_reference_scale`, which the caller applies:
            the fit then transfers between frames of different difficulty).
        range_power: ``sd`` is also multiplied by ``max(depth, 1 m) ^ range_power``
            (:func:`fusionnet.eval.holdout.inner.range_scaled_sd`; the caller applies it).
    """

    scale: float = 1.0
    dof: float = math.inf
    reference: str = "none"
    range_power: float = 0.0

    def __post_init__(self):
        if not math.isfinite(self.range_power) or self.range_power < 0:
            raise ValueError(f"range_power must be finite and >= 0, got {self.range_power}")
        if self.reference not in REFERENCES:
            raise ValueError(f"unknown reference {self.reference!r}; use one of {REFERENCES}")
        if not (math.isfinite(self.scale) and self.scale > 0):
            raise ValueError(f"scale must be finite and positive, got {self.scale}")
        if math.isnan(self.dof) or self.dof < MIN_DOF:
            raise ValueError(f"dof must be >= {MIN_DOF} (inf: Gaussian), got {self.dof}")

    @classmethod
    def fit(cls, z: torch.Tensor, reference: str = "none") -> StudentTIntervals:
        """The t whose central 68.27 % and 95.45 % intervals hold exactly those fractions of the
        standardised errors ``z`` (any shape; non-finite entries are dropped). The ratio of the two
        quantiles of ``|z|`` fixes ``dof`` (2 for a Gaussian, larger for heavier tails), the first
        quantile then the scale. Quantile ratios <= 2 (tails no heavier than a Gaussian's) give a
        Gaussian through the 68.27 % quantile.

        Raises:
            ValueError: with fewer than ``MIN_POINTS`` finite errors, or all of them zero.
        """
        a = z.detach().flatten().double().abs()
        a = a[torch.isfinite(a)].cpu()
        if a.numel() < MIN_POINTS:
            raise ValueError(f"need at least {MIN_POINTS} finite standardised errors to fit intervals, got {a.numel()}")
        q1, q2 = (float(torch.quantile(a, p)) for p in (LEVEL1, LEVEL2))
        if q1 <= 0:
            raise ValueError("the standardised errors' 68.27 % quantile is 0: nothing to calibrate on")
        ratio = q2 / q1
        if ratio <= 2.0 * (1 + 1e-12):
            return cls(q1, math.inf, reference)

        def gap(log_dof: float) -> float:
            d = math.exp(log_dof)
            return _half(LEVEL2, d) / _half(LEVEL1, d) - ratio

        lo, hi = math.log(MIN_DOF), math.log(1e7)
        if gap(lo) <= 0:  # heavier than the heaviest allowed: clamp
            dof = MIN_DOF
        elif gap(hi) >= 0:
            dof = math.inf
        else:
            dof = math.exp(optimize.brentq(gap, lo, hi, xtol=1e-10))
        return cls(q1 / _half(LEVEL1, dof), dof, reference)

    def interval(self, mean: torch.Tensor, var: torch.Tensor, level: float) -> tuple[torch.Tensor, torch.Tensor]:
        """``(lower, upper)`` of the central ``level`` predictive interval around ``mean`` (any
        shape; ``var`` the densifier's predictive variance, broadcast alike)."""
        w = self.half_width(level) * var.clamp_min(0).sqrt()
        return mean - w, mean + w

    def to_dict(self) -> dict:
        dof = "inf" if math.isinf(self.dof) else self.dof
        return {"scale": self.scale, "dof": dof, "reference": self.reference, "range_power": self.range_power}

    @classmethod
    def from_dict(cls, d: Mapping) -> StudentTIntervals:
        """From :meth:`to_dict`'s form; a missing or non-numeric key is a ``ValueError``."""
        try:
            return cls(
                float(d["scale"]), float(d["dof"]), str(d.get("reference", "none")), float(d.get("range_power", 0))
            )
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"bad interval calibration {dict(d) if isinstance(d, Mapping) else d!r}: {e}") from e

    def half_width(self, level: float) -> float:
        """Half-width of the central ``level`` interval in units of the predictive sd."""
        if not 0 < level < 1:
            raise ValueError(f"level must lie in (0, 1), got {level}")
        return self.scale * _half(level, self.dof)

    def coverage(self, err: torch.Tensor, var: torch.Tensor, level: float) -> float:
        """Fraction of the errors ``err`` (any shape) inside the central ``level`` interval."""
        w = self.half_width(level)
        return float((err.abs() <= w * var.clamp_min(0).sqrt()).double().mean())

    def nll(self, err: torch.Tensor, var: torch.Tensor, min_var: float = 1e-6) -> float:
        """Mean negative log density (nats) of the errors under the predictive."""
        e = err.double()
        s = self.scale * var.double().clamp_min(min_var).sqrt()
        if math.isinf(self.dof):
            return float((0.5 * torch.log(2 * math.pi * s * s) + 0.5 * (e / s) ** 2).mean())
        nu = torch.tensor(self.dof, dtype=torch.float64)
        c = torch.lgamma((nu + 1) / 2) - torch.lgamma(nu / 2) - 0.5 * torch.log(nu * math.pi)
        logp = c - torch.log(s) - (nu + 1) / 2 * torch.log1p((e / s) ** 2 / nu)
        return float(-logp.mean())

    def metrics(self, err: torch.Tensor, var: torch.Tensor) -> dict[str, float]:
        """``nll``, ``cov1`` (central 68.27 % interval) and ``cov2`` (95.45 %) of errors ``err``."""
        if err.numel() == 0:
            return {"nll": math.nan, "cov1": math.nan, "cov2": math.nan}
        return {
            "nll": self.nll(err, var),
            "cov1": self.coverage(err, var, LEVEL1),
            "cov2": self.coverage(err, var, LEVEL2),
        }


def save_intervals(path: str | Path, fits: Mapping[str, StudentTIntervals], **meta) -> Path:
    """Write ``fits`` (name -> intervals) and ``meta`` (what they were fitted on) as JSON."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    body = {"intervals": {k: t.to_dict() for k, t in fits.items()}, **meta}
    path.write_text(json.dumps(body, indent=1))
    return path


def load_intervals(path: str | Path) -> dict[str, StudentTIntervals]:
    """The ``name -> StudentTIntervals`` of a file of :func:`save_intervals`.

    Raises:
        FileNotFoundError: no such file. ValueError: not JSON, or no ``intervals`` mapping of
            ``{"scale", "dof"}`` entries.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"interval calibration file {path} does not exist")
    try:
        body = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not an interval calibration file (not JSON: {e})") from e
    fits = body.get("intervals") if isinstance(body, dict) else None
    if not isinstance(fits, dict) or not fits:
        raise ValueError(f"{path}: no 'intervals' mapping (name -> {{scale, dof}})")
    return {str(k): StudentTIntervals.from_dict(v) for k, v in fits.items()}


def leave_one_out_intervals(
    z: torch.Tensor, units: torch.Tensor, reference: str = "none"
) -> dict[int, StudentTIntervals]:
    """For each unit (a frame, an image sector) of the standardised errors ``z`` (N,) labelled by
    ``units`` (N,) ints, :meth:`StudentTIntervals.fit` on the errors of all *other* units: no unit's
    own errors reach its intervals.

    Raises:
        ValueError: with fewer than 2 units, or shapes that differ.
    """
    if z.shape != units.shape or z.dim() != 1:
        raise ValueError(f"z {tuple(z.shape)} and units {tuple(units.shape)} must be equal 1-d shapes")
    z, units = z.detach().double().cpu(), units.cpu()
    labels = torch.unique(units).tolist()
    if len(labels) < 2:
        raise ValueError(f"leave-one-out calibration needs at least 2 units, got {len(labels)}")
    return {int(u): StudentTIntervals.fit(z[units != u], reference) for u in labels}


def leave_one_frame_out(zs: Sequence[torch.Tensor]) -> list[StudentTIntervals]:
    """:func:`leave_one_out_intervals` with the frames' errors ``zs`` (one tensor each) as units."""
    if len(zs) < 2:
        raise ValueError(f"leave-one-frame-out calibration needs at least 2 frames, got {len(zs)}")
    flat = [z.detach().flatten().double().cpu() for z in zs]
    lab = torch.cat([torch.full((t.numel(),), k) for k, t in enumerate(flat)])
    fits = leave_one_out_intervals(torch.cat(flat), lab)
    return [fits[k] for k in range(len(flat))]


__all__ = [
    "LEVEL1",
    "LEVEL2",
    "StudentTIntervals",
    "leave_one_frame_out",
    "leave_one_out_intervals",
    "load_intervals",
    "save_intervals",
    "t_quantile",
]
