"""Free-space methods as objects: ``masks(ctx) -> {row name: (H, W) bool free-space mask}``.

Each is one class here and one file in ``configs/method/``; the evaluation scores whatever the
``method`` config group lists. A method returns several masks when it stands for a family (one
per densifier, one per learned head) and none where it does not apply (no variance, no head).
"""

from __future__ import annotations

import torch

from fusionnet.checks import check_number
from fusionnet.eval.context import FrameContext
from fusionnet.fsd.depth_rules import free_from_depth, free_probability
from fusionnet.geometry.lidar import blind_spot_range
from fusionnet.ogm import (
    GridSpec,
    conservative_fusion,
    grid_to_mask,
    image_grid,
    image_log_odds,
    lidar_grid,
    uncertainty_fusion,
)
from fusionnet.threads import map_deterministic, one_thread


class FreeSpaceMethod:
    """Base class: ``masks(ctx)`` returns row name -> (H, W) bool free-space mask.

    ``needs_detectors``: the method uses the trained SVM or heads (the task loads them only then).
    """

    needs_detectors = False

    def masks(self, ctx: FrameContext) -> dict[str, torch.Tensor]:
        raise NotImplementedError


class FreeFromDepth(FreeSpaceMethod):
    """SPEC §4 item 1: a pixel is free where the fused depth puts it on the floor (``|h| < tau``),
    for every evaluated densifier (rows ``depth:<densifier>``)."""

    def __init__(self, tau: float = 0.05):
        self.tau = float(check_number("tau", tau, low=0, above=True))

    def masks(self, ctx):
        f = ctx.frame
        return {
            f"depth:{n}": free_from_depth(ctx.densified(n).depth, f.camera, f.h_c, self.tau, f.extrinsics)
            for n in ctx.densifiers
        }


class FreeFromDepthUncertain(FreeSpaceMethod):
    """The uncertainty-aware rule ``P(|h| < tau) > p_free`` under the predictive variance (latent
    variance + measurement noise), for every densifier that returns a variance
    (rows ``depth:<densifier>-uncertain``)."""

    def __init__(self, tau: float = 0.05, p_free: float = 0.5):
        self.tau = float(check_number("tau", tau, low=0, above=True))
        self.p_free = float(check_number("p_free", p_free, low=0, above=True, high=1))

    def masks(self, ctx):
        f, out = ctx.frame, {}
        for n in ctx.densifiers:
            d = ctx.densified(n)
            if d.variance is not None:
                p = free_probability(d.depth, d.variance + d.noise_var, f.camera, f.h_c, self.tau, f.extrinsics)
                out[f"depth:{n}-uncertain"] = p > self.p_free
        return out


def svm_probability(ctx: FrameContext) -> torch.Tensor:
    """The HOG + SVM free-space probability (H, W) of the frame (computed once)."""
    if ctx.detectors.svm is None:
        raise RuntimeError("no trained image detector (HOG + SVM) in the evaluation context")
    return ctx.memo("svm_probability", lambda: ctx.detectors.svm.predict_proba(ctx.frame.grey))


def head_batch(ctx: FrameContext) -> dict:
    """The learned heads' input for the frame: grey, and the depth / variance of their densifier."""
    f = ctx.frame
    d = ctx.densified(ctx.detectors.head_densifier)
    var = torch.ones_like(d.depth) if d.variance is None else d.variance
    return {"grey": f.grey[None, None], "depth": d.depth[None, None], "var": var[None, None]}


def image_probability(ctx: FrameContext, source: str = "svm") -> torch.Tensor:
    """Free-space probability (H, W) from an image-side detector: ``svm`` (HOG + SVM) or a trained
    head by row name (``head:grey``)."""
    if source == "svm":
        return svm_probability(ctx)
    head = ctx.detectors.heads.get(source)
    if head is None:
        raise ValueError(f"image source {source!r}: no such trained head (have {sorted(ctx.detectors.heads)})")
    with torch.no_grad(), one_thread(ctx.frame.grey.device):  # conv results must not depend on threads
        return ctx.memo(("head_probability", source), lambda: torch.sigmoid(head(head_batch(ctx)))[0, 0])


class ImageDetector(FreeSpaceMethod):
    """SPEC §4 item 2: the HOG + RBF-SVM image baseline (row ``image``)."""

    needs_detectors = True

    def __init__(self, threshold: float = 0.5):
        self.threshold = float(check_number("threshold", threshold, low=0, high=1))

    def masks(self, ctx):
        return {"image": svm_probability(ctx) > self.threshold}


class _GridMethod(FreeSpaceMethod):
    """Shared grid construction (0.1 m cells, 20 m square) for the LiDAR grid and the fusions.

    ``image_source``: the image evidence of the fusions, ``svm`` (the paper's HOG + SVM) or a learned
    head (``head:grey``); rows of a non-default source are suffixed ``[<source>]``.
    """

    def __init__(
        self, resolution: float = 0.1, size: float = 20.0, obstacle_height: float = 0.10, image_source: str = "svm"
    ):
        self.spec = GridSpec(resolution, size)
        self.obstacle_height = float(check_number("obstacle_height", obstacle_height, low=0, above=True))
        self.image_source = str(image_source)
        if self.image_source != "svm" and not self.image_source.startswith("head:"):
            raise ValueError(f"image_source must be 'svm' or a head row name like 'head:grey', got {image_source!r}")
        self.suffix = "" if self.image_source == "svm" else f"[{self.image_source}]"

    def lidar_grid(self, ctx):
        f = ctx.frame
        key = ("lidar_grid", self.spec, self.obstacle_height)
        return ctx.memo(key, lambda: lidar_grid(f.points, f.h_l, self.spec, self.obstacle_height))

    def image_probability(self, ctx):
        return image_probability(ctx, self.image_source)

    def has_image_source(self, ctx) -> bool:
        """False when no head was trained (``model.enabled=false``): no row then. A head that is not
        among the trained ones is a configuration error."""
        if self.image_source == "svm":
            return True
        if not ctx.detectors.heads:
            return False
        if self.image_source not in ctx.detectors.heads:
            raise ValueError(
                f"image_source {self.image_source!r} is not a trained head (have {sorted(ctx.detectors.heads)}; "
                "add its inputs to model.ablation)"
            )
        return True

    def image_grid(self, ctx):
        f = ctx.frame
        return ctx.memo(
            ("image_grid", self.spec, self.image_source),
            lambda: image_grid(~(self.image_probability(ctx) > 0.5), f.camera, f.extrinsics, f.h_l, self.spec),
        )

    def to_mask(self, ctx, state):
        f = ctx.frame
        return grid_to_mask(state, f.camera, f.extrinsics, f.h_l, self.spec)

    def keep(self, ctx, name, state):
        """Remember a grid for the figures (``ctx.grids[name]``) and return it."""
        ctx.grids[name], ctx.grid_spec = state, self.spec
        return state


class LidarGridMethod(_GridMethod):
    """SPEC §4 item 3: the LiDAR occupancy grid (row ``lidar``)."""

    def masks(self, ctx):
        return {"lidar": self.to_mask(ctx, self.keep(ctx, "lidar", self.lidar_grid(ctx)))}


class ConservativeFusion(_GridMethod):
    """SPEC §4 item 5: a cell is free only where both the LiDAR and the image grid say free
    (row ``fusion:conservative``)."""

    needs_detectors = True

    def masks(self, ctx):
        if not self.has_image_source(ctx):
            return {}
        name = "fusion:conservative" + self.suffix
        self.keep(ctx, "image" + self.suffix, self.image_grid(ctx))
        state = conservative_fusion(self.lidar_grid(ctx), self.image_grid(ctx), self.spec)
        return {name: self.to_mask(ctx, self.keep(ctx, name, state))}


class UncertaintyFusion(_GridMethod):
    """SPEC §4 item 6: log-odds fusion that trusts the image in the LiDAR's blind spot and weights it
    by ``image_weight`` elsewhere (row ``fusion:uncertainty``).

    Args:
        image_probabilities: use the SVM's calibrated probabilities as log-odds (else its hard grid).
        blind_range: the LiDAR blind-spot radius (m); default (None): the VLP-16's at the frame's
            LiDAR height (2.28 m at the paper's 0.61 m).
    """

    needs_detectors = True

    def __init__(
        self,
        resolution: float = 0.1,
        size: float = 20.0,
        obstacle_height: float = 0.10,
        image_weight: float = 0.3,
        image_probabilities: bool = True,
        blind_range: float | None = None,
        image_source: str = "svm",
    ):
        super().__init__(resolution, size, obstacle_height, image_source)
        self.image_weight = float(check_number("image_weight", image_weight, low=0, high=1))
        self.image_probabilities = bool(image_probabilities)
        self.blind_range = None if blind_range is None else float(check_number("blind_range", blind_range, low=0))

    def masks(self, ctx):
        if not self.has_image_source(ctx):
            return {}
        f = ctx.frame
        if self.image_probabilities:
            lo = image_log_odds(1 - self.image_probability(ctx), f.camera, f.extrinsics, f.h_l, self.spec)
        else:
            lo = self.image_grid(ctx)
        blind = blind_spot_range(f.h_l) if self.blind_range is None else self.blind_range
        unc = uncertainty_fusion(self.lidar_grid(ctx), lo, blind, self.spec, self.image_weight)
        name = "fusion:uncertainty" + self.suffix
        return {name: self.to_mask(ctx, self.keep(ctx, name, unc.state))}


class LearnedHeads(FreeSpaceMethod):
    """SPEC §4 item 7: every trained learned head (rows ``head:<inputs>``), fed the depth and variance
    of the densifier it was trained on (``model.densifier``)."""

    needs_detectors = True

    def masks(self, ctx):
        heads = ctx.detectors.heads
        if not heads:
            return {}
        batch = head_batch(ctx)
        names = list(heads)
        # each head on one thread (threaded convolutions flip a few pixels otherwise), side by side
        with torch.no_grad():
            free = map_deterministic(lambda n: heads[n].predict_free(batch)[0, 0], names, ctx.frame.grey.device)
            return dict(zip(names, free, strict=True))
