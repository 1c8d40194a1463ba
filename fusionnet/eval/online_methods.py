"""The methods that learn along a sequence (SPEC §4 items 8-10): ``lidar_memory``,
``image_selfsup`` and ``fusion:probabilistic``. They share one :class:`~fusionnet.fsd.online.
OnlineFreeSpace` per sequence and settings (kept in the frame context's sequence state), so the
memory and the detector are advanced once per frame whichever rows are asked for."""

from __future__ import annotations

from collections.abc import Mapping

from fusionnet.checks import check_number
from fusionnet.eval.context import FrameContext
from fusionnet.eval.methods import FreeSpaceMethod
from fusionnet.fsd.fusion_model import FusionModel
from fusionnet.fsd.online import OnlineFreeSpace, OnlineSettings, OnlineSources
from fusionnet.fsd.step import OnlineStep
from fusionnet.geometry.lidar import blind_spot_range


def _plain(value):
    """A mapping (a Hydra node too) as plain nested dicts (anything else as it is)."""
    return {str(k): _plain(v) for k, v in value.items()} if isinstance(value, Mapping) else value


class OnlineMethod(FreeSpaceMethod):
    """Shared settings: the grid, the memory and detector settings, the label thresholds.

    Args:
        online: the online settings (:class:`~fusionnet.fsd.online.OnlineSettings`, or the mapping of
            ``ogm.online``: a missing key takes its default, an unknown one is a ValueError).
        blind_range: the blind-spot radius (m); default (None): the VLP-16's at the frames' LiDAR
            height (2.28 m at the paper's 0.61 m).
    """

    def __init__(self, online: OnlineSettings | Mapping | None = None, blind_range: float | None = None, **moved):
        if moved:
            raise ValueError(
                f"online method settings {sorted(moved)} are read from `online` now (ogm.online.<key>; "
                f"the method's YAML passes online: ${{ogm.online}})"
            )
        self.online = OnlineSettings.of(_plain(online or {}))
        self.blind_range = None if blind_range is None else float(check_number("blind_range", blind_range, low=0))

    @property
    def image_model(self) -> str:
        return self.online.image_model

    def settings(self) -> dict:
        """What the online state depends on (its cache key and the fusion fit's):
        :meth:`OnlineSettings.key <fusionnet.fsd.online.OnlineSettings.key>` and the blind range."""
        return {**self.online.key(), "blind_range": self.blind_range}

    def blind_range_at(self, h_l: float) -> float:
        """The blind-spot radius for a LiDAR ``h_l`` above the floor (``blind_range`` if given)."""
        return blind_spot_range(h_l) if self.blind_range is None else self.blind_range

    def make_online(self, h_l: float) -> OnlineFreeSpace:
        return OnlineFreeSpace(h_l, self.blind_range_at(h_l), self.online)

    def step(self, ctx: FrameContext) -> OnlineStep:
        """The sequence's online step (one per sequence and settings, shared by the online rows)."""
        if ctx.sequence is None:
            raise RuntimeError(f"{type(self).__name__} needs the frame's sequence state (frames in order)")
        key = ("online-step", repr(sorted(self.settings().items())))
        return ctx.sequence.get(key, lambda: OnlineStep(self.make_online(ctx.frame.h_l), stream=self.online.stream))

    def sources(self, ctx: FrameContext) -> OnlineSources:
        """This frame's online sources (the shared state advanced once per frame)."""
        if ctx.sequence is None:
            raise RuntimeError(f"{type(self).__name__} needs the frame's sequence state (frames in order)")
        key = ("online", repr(sorted(self.settings().items())))

        def advance():
            src = self.step(ctx).advance(ctx.frame, ctx.sequence.sweeps)
            ctx.timings["lidar_memory"] = src.ms_memory
            ctx.timings[f"image_selfsup[{self.image_model}]"] = src.ms_image
            return src

        return ctx.memo(key, advance)


class LidarMemoryMethod(OnlineMethod):
    """SPEC §4 item 8 (row ``lidar_memory``): free where the memory's log-odds at the pixel's floor
    cell say free (< 0); cells it holds no evidence on are not free."""

    def masks(self, ctx):
        src = self.sources(ctx)
        return {"lidar_memory": (src.zone >= 0) & (src.memory < 0)}


class SelfSupervisedImage(OnlineMethod):
    """SPEC §4 item 9 (row ``image_selfsup``, or ``row``): the online detector's ``P(free) > 0.5``;
    ``image_model`` (``knn`` or ``conv``) overrides ``online``'s for this row."""

    def __init__(self, row: str = "image_selfsup", image_model: str | None = None, **kw):
        if image_model is not None:  # this row's detector (row image_selfsup_conv), the rest shared
            kw["online"] = OnlineSettings.of(_plain(kw.get("online") or {})).merged({"image_model": image_model})
        super().__init__(**kw)
        self.row = str(row)

    def masks(self, ctx):
        p = self.sources(ctx).p_image
        ctx.probabilities[self.row] = p
        return {self.row: p > 0.5}


class ProbabilisticFusion(OnlineMethod):
    """SPEC §4 item 10 (row ``fusion:probabilistic``): the fused ``P(free) > threshold``.

    Args:
        densifier: the depth source (a name among the evaluated or extra densifiers; default ``gp``).
        tau: the depth rule's floor tolerance (m). threshold: the decision probability.
        Others: :class:`OnlineMethod`.

    Two rows: ``fusion:probabilistic`` (the calibrated fit: ``P(free)`` as it is) and
    ``fusion:probabilistic-safe`` (the fit that weighs hazard pixels up to a false-free budget on
    the training rendering, :func:`fusionnet.train.fusion.fit_fusion`). The task fits both on the
    training rendering before scoring and sets ``models``.
    """

    def __init__(self, densifier: str = "gp", tau: float = 0.05, threshold: float = 0.5, **kw):
        super().__init__(**kw)
        self.densifier, self.threshold = str(densifier), float(threshold)
        self.tau = float(check_number("tau", tau, low=0, above=True))
        if not 0.0 < self.threshold < 1.0:
            raise ValueError(f"fusion threshold must lie in (0, 1), got {threshold!r}")
        self.models: dict[str, FusionModel] = {}

    def masks(self, ctx):
        missing = {"calibrated", "safe"} - set(self.models)
        if missing:
            raise RuntimeError(
                f"the probabilistic fusion has no fitted {sorted(missing)} weights (the task fits them first)"
            )
        src = self.sources(ctx)
        d = ctx.densified(self.densifier)
        fused = self.step(ctx).fuse(src, ctx.frame, d.depth, d.variance, d.noise_var, self.models, self.tau)
        out = {}
        for model, row in (("calibrated", "fusion:probabilistic"), ("safe", "fusion:probabilistic-safe")):
            ctx.probabilities[row] = fused.p_free[model]
            out[row] = fused.p_free[model] > self.threshold
        return out
