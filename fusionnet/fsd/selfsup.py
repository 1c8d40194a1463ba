"""Self-supervised image free-space detector (SPEC §4 item 9; after Sanberg et al. 2017 and
Dahlkamp et al. 2006): trained online, per sequence, on labels the LiDAR gives.

Per pixel, :func:`pixel_features`: colour, chromaticity, spread and gradient at a fine scale, and
colour and spread over a window of fixed size on the floor (floor-distance aware: the same floor
looks the same near the robot and far ahead), plus the log distance at which the pixel's ray meets
the floor. The model is a k-nearest-neighbour vote among a bank of labelled pixels of the latest
frames (standardised features): non-parametric, so a floor that changes along the drive (paving to
grass) or one odd frame cannot pull a global decision surface astray (a quadratic logistic
regression did: its held-out accuracy fell to 0.5 on some training-rendering frames). Training
pixels come from earlier frames only: pixels whose floor cell the LiDAR memory
(:mod:`fusionnet.ogm.memory`) is confident about at that frame, free or occupied. Before a frame's
labels join the bank the current bank is scored on them: those held-out (score, label) pairs fit
the Platt scaling that makes the output a calibrated ``P(free)`` and measure how reliable
the detector is on this floor (the slope: 0 for a detector that knows nothing).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import kornia
import torch
import torch.nn.functional as F

from fusionnet.checks import check_flag, check_number, settings_of, updated
from fusionnet.features.windows import integral_image, window_means
from fusionnet.threads import map_deterministic

CLIP = 4.0
"""Standardised features are clipped to +-CLIP before the products (no wild extrapolation)."""
MIN_SPREAD = 0.02
"""Floor of a feature's standardising spread (a feature constant on the first frames stays tame)."""


VOTE_CHUNK = 256
"""Query pixels per distance block of the vote (a block of 256 x bank distances stays in cache:
about 1.3x faster than 8192 on one core, the same neighbours)."""

VOTE_BLOCK = 8 * VOTE_CHUNK
"""Query pixels per piece of work handed to a CPU thread."""

FEATURES_VERSION = 3
"""Changes when :func:`pixel_features` or the vote give other values (cached fusion fits are keyed by
it); 2: window means from integral images in float64 (1: kornia's float32 box filters); 3: the
coarse-to-fine vote's budget fallback votes the pixels at an edge of the floor (the full vote is
unchanged)."""

SCALES = (3, 5, 9, 17, 33)
"""Box sizes (pixels) of the metric-window statistics; each pixel takes the one nearest its window."""


FEATURE_MARGIN = SCALES[-1] // 2 + 2
"""Rows above a pixel that its features read: the largest window's radius, and the gradient's row
of fine means (one row, which reads one more)."""


def floor_scale(floor_xy: torch.Tensor, floor: torch.Tensor) -> torch.Tensor:
    """Metres of floor per pixel (H, W) from where each pixel's ray meets the floor (H, W, 2): the
    geometric mean of the steps to the next row and column (``inf`` off the floor)."""
    dr = torch.linalg.vector_norm(torch.diff(floor_xy, dim=0, append=floor_xy[-1:] * 2 - floor_xy[-2:-1]), dim=-1)
    dc = torch.linalg.vector_norm(torch.diff(floor_xy, dim=1, append=floor_xy[:, -1:] * 2 - floor_xy[:, -2:-1]), dim=-1)
    m = (dr * dc).clamp_min(0).sqrt()
    return torch.where(floor & torch.isfinite(m), m, torch.full_like(m, math.inf))


def pixel_features(
    rgb: torch.Tensor, floor_xy: torch.Tensor, floor: torch.Tensor, window: float = 0.25
) -> torch.Tensor:
    """Per-pixel features (F, H, W) float32 of an RGB image, floor-distance aware: besides fine-scale
    colour, chromaticity, spread and gradient, the colour and grey-level spread over a window of
    ``window`` metres of floor (its size in pixels shrinks with distance), so the same floor looks
    the same near the robot and far ahead, and the log distance to the floor point.

    Args:
        rgb: (H, W, 3) uint8 or float in [0, 1].
        floor_xy: (H, W, 2) where each pixel's ray meets the floor (LiDAR frame, m).
        floor: (H, W) bool, the ray meets the floor.

    Example:
        >>> xy = torch.stack(torch.meshgrid(torch.arange(8.0), torch.arange(8.0), indexing="ij"), -1)
        >>> pixel_features(torch.zeros(8, 8, 3, dtype=torch.uint8), xy, torch.ones(8, 8, dtype=torch.bool)).shape
        torch.Size([12, 8, 8])
    """
    if rgb.ndim != 3 or rgb.shape[-1] != 3:
        raise ValueError(f"rgb must be (H, W, 3), got {tuple(rgb.shape)}")
    if floor_xy.shape != (*rgb.shape[:2], 2) or floor.shape != rgb.shape[:2]:
        raise ValueError(f"floor_xy {tuple(floor_xy.shape)} / floor {tuple(floor.shape)} do not match the image")
    x = rgb.float() / 255.0 if rgb.dtype == torch.uint8 else rgb.float()
    x = x.permute(2, 0, 1)  # (3, H, W)
    x2 = torch.cat((x, x.mean(0, keepdim=True).square()), 0)  # RGB and grey^2
    # each pixel's window: the scale nearest (in log) to `window` metres of floor
    px = (window / floor_scale(floor_xy, floor).to(x)).clamp(1, SCALES[-1])
    logs = torch.tensor(SCALES, dtype=x.dtype, device=x.device).log()
    pick = torch.bucketize(px.log(), (logs[1:] + logs[:-1]) / 2)  # ties to the smaller window
    radii = torch.tensor([k // 2 for k in SCALES], device=x.device)
    table = integral_image(x2, SCALES[-1] // 2)  # replicate-padded, as kornia's box_blur(border_type="replicate")
    fine = window_means(table, SCALES[-1] // 2, SCALES[0] // 2).to(x.dtype)
    win = window_means(table, SCALES[-1] // 2, radii[pick]).to(x.dtype)
    grey_f = fine[:3].mean(0)
    spread_f = (fine[3] - grey_f.square()).clamp_min(0).sqrt()
    grey_w = win[:3].mean(0)
    spread_w = (win[3] - grey_w.square()).clamp_min(0).sqrt()
    chroma = fine[:3] / fine[:3].sum(0, keepdim=True).clamp_min(1e-3)
    grad = kornia.filters.sobel(grey_f[None, None])[0, 0]
    d = torch.linalg.vector_norm(floor_xy.to(x), dim=-1)
    logd = torch.where(floor & torch.isfinite(d), d.clamp_min(0.05).log(), torch.zeros_like(d))
    return torch.cat((fine[:3], win[:3], chroma[:2], spread_f[None], spread_w[None], grad[None], logd[None]), 0)


def newton_logistic(
    x: torch.Tensor,
    y: torch.Tensor,
    w: torch.Tensor | None = None,
    ridge: float = 1e-2,
    steps: int = 4,
    weight: torch.Tensor | None = None,
) -> torch.Tensor:
    """Weights of an L2-regularised logistic regression ``P(y=1) = sigmoid(x @ w)`` by damped Newton
    steps (float64; the constant column, column 0, is not regularised).

    Args:
        x: (N, D) design. y: (N,) labels in {0, 1}. w: (D,) start (zeros if None).
        weight: (N,) sample weights (ones if None).
    """
    x, y = x.double(), y.double()
    sw = torch.ones_like(y) if weight is None else weight.double()
    w = torch.zeros(x.shape[1], dtype=torch.float64, device=x.device) if w is None else w.double().clone()
    total = max(float(sw.sum()), 1.0)
    reg = torch.full((x.shape[1],), ridge * total, dtype=torch.float64, device=x.device)
    reg[0] = 1e-8 * total
    for _ in range(steps):
        z = x @ w
        p = torch.sigmoid(z)
        g = x.T @ (sw * (p - y)) + reg * w
        h = (x * (sw * p * (1 - p)).clamp_min(1e-9)[:, None]).T @ x + torch.diag(reg)
        delta = torch.linalg.solve(h, g)
        w = w - delta.clamp(-10, 10)
    return w


def refined_votes(vote, feats: torch.Tensor, mask: torch.Tensor, budget: float = 1.0) -> torch.Tensor:
    """Votes (H, W) float32 of the pixels of features (F, H, W) where ``mask`` (H, W) is True (0
    elsewhere), coarse to fine: ``vote`` (features (N, F) -> (N,)) runs on every 2nd pixel each way
    first; a pixel whose coarse neighbours (the 3 x 3 around its coarse pixel) are all in the mask
    and voted the same value takes that value, every other masked pixel is voted itself. Exact where
    a vote is constant over a coarse neighbourhood; a detail smaller than two pixels between coarse
    pixels that agree is lost. When more than ``budget`` of the masked pixels off the coarse lattice
    would need their own vote (a vote that varies everywhere), they take their coarse pixel's vote
    instead (the vote at twice the stride), so the cost stays bounded; those whose coarse pixel is
    off the mask (an edge of the floor) are still voted themselves.

    Example:
        >>> f = torch.zeros(1, 6, 6); f[0, :, 4:] = 1.0
        >>> calls = []
        >>> def vote(x):
        ...     calls.append(len(x))
        ...     return x[:, 0] * 2
        >>> out = refined_votes(vote, f, torch.ones(6, 6, dtype=torch.bool))
        >>> bool(torch.equal(out, f[0] * 2)), calls
        (True, [9, 18])
    """
    H, W = mask.shape
    flat = feats.reshape(feats.shape[0], -1).T
    out = torch.zeros(H * W, dtype=torch.float32, device=feats.device)
    cmask = mask[::2, ::2]
    coarse = torch.zeros(cmask.shape, dtype=torch.float32, device=feats.device)
    cq = feats[:, ::2, ::2].reshape(feats.shape[0], -1).T[cmask.reshape(-1)]
    coarse.view(-1)[cmask.reshape(-1)] = vote(cq).float()
    # an unmasked coarse pixel breaks the agreement: +inf in the max, -inf in the min
    hi = F.max_pool2d(torch.where(cmask, coarse, math.inf)[None, None], 3, 1, 1)[0, 0]
    lo = -F.max_pool2d(torch.where(cmask, -coarse, math.inf)[None, None], 3, 1, 1)[0, 0]
    agree = (hi == lo).repeat_interleave(2, 0).repeat_interleave(2, 1)[:H, :W]
    up = coarse.repeat_interleave(2, 0).repeat_interleave(2, 1)[:H, :W]
    on_coarse = torch.zeros_like(mask)
    on_coarse[::2, ::2] = cmask
    take = (mask & (agree | on_coarse)).reshape(-1)
    out[take] = up.reshape(-1)[take]
    todo = (mask.reshape(-1) & ~take).nonzero().squeeze(1)
    if todo.numel() > budget * max(int(mask.sum()) - int(cmask.sum()), 1):  # a vote that varies everywhere
        # the coarse vote stands where there is one; a pixel whose coarse pixel is off the mask (an
        # edge of the floor) is still voted itself
        covered = cmask.repeat_interleave(2, 0).repeat_interleave(2, 1)[:H, :W].reshape(-1)[todo]
        out[todo[covered]] = up.reshape(-1)[todo[covered]]
        todo = todo[~covered]
    if todo.numel():
        out[todo] = vote(flat[todo]).float()
    return out.view(H, W)


@dataclass(frozen=True)
class KnnSettings:
    """The k-NN detector's settings (``ogm.online.selfsup``; the same defaults), checked when built.

    Attributes:
        per_frame: labelled pixels sampled per frame (half free, half occupied where possible).
        buffer_frames: the frames whose samples make the bank (the latest ones).
        bank: samples drawn from those frames for the vote. k: neighbours that vote.
        stride: the vote is taken on every ``stride``-th pixel in each direction (nearest upsampled).
        refine: vote coarse to fine: first on every 2nd pixel of the stride lattice; a lattice pixel
            whose 3 x 3 coarse neighbours all voted alike takes that vote, the others (near an edge
            of the vote, or of the floor) are voted themselves, unless more than ``refine_budget``
            of them would be (then the coarse vote stands: :func:`refined_votes`). About half the
            queries on the scenarios; off (every lattice pixel voted) by default.
        refine_budget: that share (0-1]. On the scenarios' training and development renderings
            (seeds 1 and 3) a median of 22-24 % of a frame's lattice pixels between coarse ones
            needed their own vote, over half in 18 of 162 frames; on the three KITTI object
            frames, where the vote varies from pixel to pixel on the road, 65-91 %.
        seed: the sampling generator's seed (results repeat exactly).
    """

    per_frame: int = 3000
    buffer_frames: int = 8
    bank: int = 2048
    k: int = 15
    stride: int = 2
    refine: bool = False
    refine_budget: float = 0.5
    seed: int = 0

    def __post_init__(self):
        for name, lo in (("per_frame", 10), ("buffer_frames", 1), ("bank", 1), ("k", 1), ("stride", 1)):
            check_number(f"selfsup.{name}", getattr(self, name), lo, integer=True)
        if self.k > self.bank:
            raise ValueError(f"selfsup.k ({self.k}) must not exceed selfsup.bank ({self.bank})")
        check_flag("selfsup.refine", self.refine)
        b = self.refine_budget
        if isinstance(b, bool) or not isinstance(b, int | float) or not 0 < b <= 1:
            raise ValueError(f"selfsup.refine_budget must be a share in (0, 1], got {b!r}")
        object.__setattr__(self, "refine_budget", float(b))
        check_number("selfsup.seed", self.seed, integer=True)

    @classmethod
    def of(cls, settings: KnnSettings | Mapping | None) -> KnnSettings:
        """From a mapping of some fields (the others their defaults), an instance or None."""
        return settings_of(cls, settings, "selfsup")


class SelfSupervisedDetector:
    """Online ``P(free)`` per pixel from LiDAR-labelled pixels of earlier frames (module doc).

    Call :meth:`predict` on a frame first (it uses only what was learnt before), then
    :meth:`learn` with that frame's LiDAR labels.

    Args:
        settings: a :class:`KnnSettings` (or a mapping of its fields; None: the defaults).
        fields: single fields of :class:`KnnSettings` over ``settings`` (e.g. ``k=5``).
    """

    def __init__(self, settings: KnnSettings | Mapping | None = None, **fields):
        s = self.settings = updated(KnnSettings.of(settings), fields)
        self.refine, self.refine_budget = s.refine, s.refine_budget
        self.per_frame, self.buffer_frames, self.bank, self.k, self.stride = (
            s.per_frame,
            s.buffer_frames,
            s.bank,
            s.k,
            s.stride,
        )
        self.seed = int(s.seed)
        self.gen = torch.Generator().manual_seed(self.seed)
        self._x: list[torch.Tensor] = []
        self._y: list[torch.Tensor] = []
        self._cal: list[tuple[torch.Tensor, torch.Tensor]] = []
        self._bank: tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor] | None = None
        self.platt = torch.tensor([1.0, 0.0], dtype=torch.float64)

    @property
    def trained(self) -> bool:
        return self._bank is not None

    def features(self, rgb: torch.Tensor, floor_xy: torch.Tensor, floor: torch.Tensor) -> torch.Tensor:
        """The vote's per-pixel features of a frame (:func:`pixel_features`) on the rows from
        :data:`FEATURE_MARGIN` above the first row with a ``floor`` pixel (0 above them: the vote
        and its lessons read floor pixels only, whose windows stay inside those rows, so their
        features are the whole image's; the horizon's upper half costs nothing)."""
        rows = torch.nonzero(floor.any(1))
        r0 = max(0, int(rows[0]) - FEATURE_MARGIN) if rows.numel() else 0
        if r0 == 0:
            return pixel_features(rgb, floor_xy, floor)
        return F.pad(pixel_features(rgb[r0:], floor_xy[r0:], floor[r0:]), (0, 0, r0, 0))

    def scores(self, feats: torch.Tensor) -> torch.Tensor:
        """Vote logits ``log((n_free + 1/2) / (n_occupied + 1/2))`` (N,) of features (N, F). Blocks of
        query rows run side by side on the CPU's threads, each on one thread (the same result on
        any number of threads: :func:`~fusionnet.threads.map_deterministic`)."""
        assert self._bank is not None
        xb, yb, mu, sd = (t.to(feats.device) for t in self._bank)
        q = ((feats.float() - mu) / sd).clamp(-CLIP, CLIP)
        # squared distances as one product of augmented rows, [-2q, |q|^2, 1] . [x, 1, |x|^2]: the
        # products of torch.cdist's matrix path without its clamp and square root, which do not
        # change the order (the k nearest are the same)
        xa = torch.cat((xb, torch.ones_like(xb[:, :1]), (xb * xb).sum(1, keepdim=True)), 1).T.contiguous()

        def vote(start: int) -> torch.Tensor:
            out = []
            for s in range(start, min(start + VOTE_BLOCK, q.shape[0]), VOTE_CHUNK):
                qc = q[s : s + VOTE_CHUNK]
                d2 = torch.cat((qc * -2, (qc * qc).sum(1, keepdim=True), torch.ones_like(qc[:, :1])), 1) @ xa
                nf = yb[d2.topk(self.k, dim=1, largest=False).indices].sum(1)
                out.append(torch.log((nf + 0.5) / (self.k - nf + 0.5)))
            return torch.cat(out)

        out = list(map_deterministic(vote, range(0, q.shape[0], VOTE_BLOCK), q.device))
        return torch.cat(out) if out else q.new_zeros(0)

    def predict(self, feats: torch.Tensor, floor: torch.Tensor) -> torch.Tensor:
        """Calibrated ``P(free)`` (H, W) from features (F, H, W); 0 where ``floor`` (H, W) is False
        (the ray never meets the floor), 0.5 everywhere else before anything was learnt."""
        out = torch.zeros(floor.shape, dtype=torch.float32, device=feats.device)
        if not self.trained:
            return torch.where(floor, torch.full_like(out, 0.5), out)
        st = self.stride
        sub = feats[:, ::st, ::st]
        fsub = floor[::st, ::st] | F.max_pool2d(floor[None, None].float(), st, st, ceil_mode=True)[0, 0].bool()
        p = torch.zeros(fsub.shape, dtype=torch.float32, device=feats.device)
        if self.refine:
            s = refined_votes(self.scores, sub, fsub, self.refine_budget)[fsub].double()
        else:
            s = self.scores(sub.reshape(sub.shape[0], -1).T[fsub.reshape(-1)]).double()
        p.view(-1)[fsub.reshape(-1)] = torch.sigmoid(self.platt[0].to(s) * s + self.platt[1].to(s)).float()
        up = p.repeat_interleave(st, 0).repeat_interleave(st, 1)[: floor.shape[0], : floor.shape[1]]
        return torch.where(floor, up, out)

    def learn(self, feats: torch.Tensor, labels: torch.Tensor) -> None:
        """Add a frame's labelled pixels (labels (H, W) int8: 1 free, 0 occupied, -1 none): first
        scored by the current bank (held out: the Platt scaling), then added to the bank."""
        f = feats.reshape(feats.shape[0], -1).T
        y = labels.reshape(-1)
        idx = []
        for cls in (1, 0):
            cand = torch.nonzero(y == cls).squeeze(1)
            if cand.numel():
                take = torch.randperm(cand.numel(), generator=self.gen)[: self.per_frame // 2]
                idx.append(cand[take.to(cand.device)])
        if not idx:
            return
        sel = torch.cat(idx)
        fx, fy = f[sel].float().cpu(), y[sel].double().cpu()
        held_out = self.scores(fx).double() if self.trained and fy.min() != fy.max() else None
        if held_out is not None:  # held-out check of the bank on the new frame
            self._cal = [*self._cal, (held_out, fy)][-self.buffer_frames :]
            s = torch.cat([c[0] for c in self._cal])
            t = torch.cat([c[1] for c in self._cal])
            self.platt = newton_logistic(torch.stack((torch.ones_like(s), s), 1), t, None, 1e-6, 8).flip(0)
        self._x = [*self._x, fx][-self.buffer_frames :]
        self._y = [*self._y, fy.float()][-self.buffer_frames :]
        x, yy = torch.cat(self._x), torch.cat(self._y)
        if yy.min() == yy.max() or len(yy) < self.k:  # one class only so far: nothing to tell apart
            return
        take = torch.randperm(len(yy), generator=self.gen)[: self.bank]
        mu, sd = x.mean(0), x.std(0).clamp_min(MIN_SPREAD)
        self._bank = (((x[take] - mu) / sd).clamp(-CLIP, CLIP), yy[take], mu, sd)

    @property
    def reliability(self) -> float:
        """The Platt slope: how much of the vote survives the held-out check (0: none)."""
        return float(self.platt[0])
