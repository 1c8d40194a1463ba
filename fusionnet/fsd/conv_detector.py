"""Online fully convolutional image free-space detector (SPEC §4 item 9; after Sanberg et al. 2017:
a small FCN trained self-supervised and online, per drive, on the other sensor's labels).

The network sees the RGB image and, per pixel, the log distance at which its ray meets the floor
(so the same floor can look different near the robot and far ahead) and whether it meets it at all.
A space-to-depth stem (each ``stride`` x ``stride`` block of pixels becomes one cell of
``5 * stride**2`` channels: every pixel's value is kept, so fine texture survives) feeds three
3 x 3 convolutions with dilations 1, 2 and 4 (context of ~15 cells, 60 pixels at stride 4) and a
1 x 1 output: a free-space logit per cell, bilinearly upsampled to the image.

Training is online: :meth:`ConvDetector.learn` keeps the latest ``buffer_frames`` frames' inputs and
LiDAR labels (earlier frames only: the caller predicts a frame before it learns from it) and takes
``steps`` Adam steps per frame on ``batch`` random crops of ``crop`` x ``crop`` cells, each centred on
a labelled cell (half on free, half on occupied ones), with a class-balanced logistic loss. Before a
frame's labels join the buffer the current network is scored on them: those held-out (logit, label)
pairs fit the Platt scaling that makes the output a calibrated ``P(free)``, as for the k-NN vote
(:class:`fusionnet.fsd.selfsup.SelfSupervisedDetector`). Every random draw comes from the
detector's own seeded generator, and the caller runs it on one CPU thread
(:func:`fusionnet.threads.one_thread`), so results repeat exactly whatever the thread count.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from fusionnet.checks import check_number, settings_of, updated
from fusionnet.fsd.selfsup import newton_logistic

CONTEXT_CELLS = 16
"""Cell rows above the first floor row that the network also sees (its receptive field: the floor's
top rows keep their context while the sky and ceiling rows cost nothing)."""

CHANNELS_IN = 5
"""Input channels per pixel: R, G, B (centred), log floor distance (scaled), on-floor flag."""


def conv_inputs(rgb: torch.Tensor, floor_xy: torch.Tensor, floor: torch.Tensor) -> torch.Tensor:
    """The network's per-pixel input (5, H, W) float32: RGB in [-0.5, 0.5], ``log(distance) / 2``
    of the floor point (0 off the floor) and the on-floor flag.

    Args:
        rgb: (H, W, 3) uint8 or float in [0, 1]. floor_xy: (H, W, 2) floor points (m).
        floor: (H, W) bool, the ray meets the floor.
    """
    if rgb.ndim != 3 or rgb.shape[-1] != 3:
        raise ValueError(f"rgb must be (H, W, 3), got {tuple(rgb.shape)}")
    if floor_xy.shape != (*rgb.shape[:2], 2) or floor.shape != rgb.shape[:2]:
        raise ValueError(f"floor_xy {tuple(floor_xy.shape)} / floor {tuple(floor.shape)} do not match the image")
    x = rgb.float() / 255.0 if rgb.dtype == torch.uint8 else rgb.float()
    d = torch.linalg.vector_norm(floor_xy.float(), dim=-1)
    ok = floor & torch.isfinite(d)
    logd = torch.where(ok, d.clamp_min(0.05).log() / 2, torch.zeros_like(d))
    c = x.permute(2, 0, 1)
    mu = c.mean((1, 2), keepdim=True)
    sd = c.std().clamp_min(0.02) * 2  # one spread for the three channels: the colour's balance is kept
    return torch.cat(((c - mu) / sd, logd[None], ok[None].float()), 0)


@dataclass
class ConvInput:
    """A frame's network input: the cells (5 s^2, h, w) from image row ``row0`` down, the image's
    (H, W), and the network's logits on them once computed (the prediction's, reused by the lesson)."""

    cells: torch.Tensor
    row0: int
    shape: tuple[int, ...]
    logits: torch.Tensor | None = None


class FreeSpaceFCN(nn.Module):
    """Space-to-depth stem, three dilated 3 x 3 convolutions, a 1 x 1 logit (module doc)."""

    def __init__(self, stride: int = 2, width: int = 16):
        super().__init__()
        self.stride = stride
        self.stem = nn.Conv2d(CHANNELS_IN * stride * stride, width, 1)
        self.body = nn.ModuleList(nn.Conv2d(width, width, 3, padding=d, dilation=d) for d in (1, 2, 4))
        self.head = nn.Conv2d(width, 1, 1)

    def cells(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 5, H, W) pixels -> (B, 5 s^2, ceil(H/s), ceil(W/s)) cells (replicate-padded)."""
        s = self.stride
        ph, pw = (-x.shape[-2]) % s, (-x.shape[-1]) % s
        if ph or pw:
            x = F.pad(x, (0, pw, 0, ph), mode="replicate")
        return F.pixel_unshuffle(x, s)

    def forward(self, cells: torch.Tensor) -> torch.Tensor:
        """Cells (B, 5 s^2, h, w) -> logits (B, 1, h, w)."""
        z = F.relu(self.stem(cells))
        for conv in self.body:
            z = F.relu(conv(z)) + z
        return self.head(z)


def cell_labels(labels: torch.Tensor, stride: int) -> torch.Tensor:
    """Pixel labels (H, W) int8 (1 free, 0 occupied, -1 none) -> cell labels (h, w) int8: occupied
    where at least half the cell's pixels are occupied labels, free where at least half are free
    labels and none is occupied, else none."""
    s = stride
    lab = labels[None, None].float()
    ph, pw = (-labels.shape[-2]) % s, (-labels.shape[-1]) % s
    if ph or pw:
        lab = F.pad(lab, (0, pw, 0, ph), value=-1.0)
    occ = F.avg_pool2d((lab == 0).float(), s)[0, 0]
    free = F.avg_pool2d((lab == 1).float(), s)[0, 0]
    out = torch.full(occ.shape, -1, dtype=torch.int8, device=labels.device)
    out[(free >= 0.5) & (occ == 0)] = 1
    out[occ >= 0.5] = 0
    return out


@dataclass(frozen=True)
class ConvSettings:
    """The online FCN's settings (``ogm.online.conv``; the same defaults), checked when built.

    Attributes:
        stride: pixels per cell side (the network's resolution is the image's / stride).
        width: channels of the hidden layers.
        steps: Adam steps per frame. batch: crops per step. crop: crop side (cells).
        lr: Adam's learning rate. buffer_frames: the latest frames the crops are drawn from.
        calib_pixels: labelled cells per frame kept for the Platt scaling (half free, half occupied).
        warmup: the first lessons take steps until this many were taken in all (a network that
            starts from random weights needs more than ``steps`` before its first prediction).
        seed: the generator of the initial weights and of the crops (results repeat exactly).
    """

    stride: int = 2
    width: int = 16
    steps: int = 8
    batch: int = 8
    crop: int = 32
    lr: float = 0.01
    buffer_frames: int = 8
    calib_pixels: int = 3000
    warmup: int = 100
    seed: int = 0

    def __post_init__(self):
        lows = {"stride": 1, "width": 1, "steps": 0, "batch": 1, "crop": 4, "buffer_frames": 1,
                "calib_pixels": 10, "warmup": 0}  # fmt: skip
        for name, lo in lows.items():
            check_number(f"conv.{name}", getattr(self, name), low=lo, integer=True)
        object.__setattr__(self, "lr", float(check_number("conv.lr", self.lr, low=0, high=10, above=True)))
        check_number("conv.seed", self.seed, integer=True)

    @classmethod
    def of(cls, settings: ConvSettings | Mapping | None) -> ConvSettings:
        """From a mapping of some fields (the others their defaults), an instance or None."""
        return settings_of(cls, settings, "conv")


class ConvDetector:
    """Online ``P(free)`` per pixel from a small FCN taught by LiDAR labels of earlier frames.

    Same protocol as :class:`fusionnet.fsd.selfsup.SelfSupervisedDetector`: :meth:`features` of a
    frame, :meth:`predict` (what was learnt before), then :meth:`learn` with its labels.

    Args:
        settings: a :class:`ConvSettings` (or a mapping of its fields; None: the defaults).
        fields: single fields of :class:`ConvSettings` over ``settings`` (e.g. ``steps=4``).
    """

    def __init__(self, settings: ConvSettings | Mapping | None = None, **fields):
        c = self.settings = updated(ConvSettings.of(settings), fields)
        stride, width = c.stride, c.width
        self.stride, self.steps, self.batch, self.crop, self.lr = c.stride, c.steps, c.batch, c.crop, c.lr
        self.buffer_frames, self.calib_pixels, self.warmup, self.seed = (
            c.buffer_frames,
            c.calib_pixels,
            c.warmup,
            c.seed,
        )
        self.gen = torch.Generator().manual_seed(self.seed)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            self.net = FreeSpaceFCN(stride, width)
        self.opt: torch.optim.Optimizer | None = None
        self._buffer: list[tuple[torch.Tensor, torch.Tensor]] = []
        self._cal: list[tuple[torch.Tensor, torch.Tensor]] = []
        self._trained = False
        self._steps_done = 0
        self.platt = torch.tensor([1.0, 0.0], dtype=torch.float64)

    @property
    def trained(self) -> bool:
        return self._trained

    def features(self, rgb: torch.Tensor, floor_xy: torch.Tensor, floor: torch.Tensor) -> ConvInput:
        """The network's input cells of a frame (:func:`conv_inputs`, space to depth), from
        :data:`CONTEXT_CELLS` cell rows above the first row whose rays meet the floor."""
        rows = torch.nonzero(floor.any(1))
        first = int(rows[0]) // self.stride if rows.numel() else 0
        row0 = max(0, first - CONTEXT_CELLS) * self.stride
        cells = self.net.cells(conv_inputs(rgb, floor_xy, floor)[None, :, row0:])[0]
        return ConvInput(cells, row0, tuple(floor.shape))

    def _logits(self, x: ConvInput) -> torch.Tensor:
        if x.logits is None:
            net = self.net.to(x.cells.device)
            with torch.inference_mode():
                x.logits = net(x.cells[None])[0, 0]
        return x.logits

    def predict(self, x: ConvInput, floor: torch.Tensor) -> torch.Tensor:
        """Calibrated ``P(free)`` (H, W) of a frame; 0 where ``floor`` (H, W) is False, 0.5 everywhere
        else before anything was learnt."""
        out = torch.zeros(floor.shape, dtype=torch.float32, device=x.cells.device)
        if not self._trained:
            return torch.where(floor, torch.full_like(out, 0.5), out)
        z = self._logits(x)
        a, b = (float(v) for v in self.platt)
        h, w = z.shape
        up = F.interpolate((a * z + b)[None, None], size=(h * self.stride, w * self.stride), mode="bilinear")
        out[x.row0 :] = torch.sigmoid(up[0, 0, : floor.shape[0] - x.row0, : floor.shape[1]])
        return torch.where(floor, out, torch.zeros_like(out))

    def _balanced(self, lab: torch.Tensor, n: int) -> torch.Tensor:
        """Up to ``n`` flat indices of labelled cells, half free and half occupied where possible."""
        idx = []
        for cls in (1, 0):
            cand = torch.nonzero(lab.reshape(-1) == cls).squeeze(1)
            if cand.numel():
                take = torch.randperm(cand.numel(), generator=self.gen)[: n // 2]
                idx.append(cand[take.to(cand.device)])
        return torch.cat(idx) if idx else torch.zeros(0, dtype=torch.long, device=lab.device)

    def learn(self, x: ConvInput, labels: torch.Tensor) -> None:
        """Learn from a frame's labels (H, W) int8 (1 free, 0 occupied, -1 none): first the current
        network's held-out logits on them (those :meth:`predict` computed) refit the Platt scaling,
        then the frame joins the buffer and the network takes ``steps`` optimiser steps."""
        if tuple(labels.shape) != x.shape:
            raise ValueError(f"labels {tuple(labels.shape)} do not match the frame {x.shape}")
        lab = cell_labels(labels[x.row0 :], self.stride)
        sel = self._balanced(lab, self.calib_pixels)
        if sel.numel() == 0:
            return
        y = lab.reshape(-1)[sel].double().cpu()
        if self._trained and y.min() != y.max():  # held-out check of the current network on the new frame
            s = self._logits(x).reshape(-1)[sel].double().cpu()
            self._cal = [*self._cal, (s, y)][-self.buffer_frames :]
            s = torch.cat([c[0] for c in self._cal])
            t = torch.cat([c[1] for c in self._cal])
            self.platt = newton_logistic(torch.stack((torch.ones_like(s), s), 1), t, None, 1e-6, 8).flip(0)
        self._buffer = [*self._buffer, (x.cells, lab)][-self.buffer_frames :]
        if not any(bool((b[1] == 0).any()) for b in self._buffer) or not any(
            bool((b[1] == 1).any()) for b in self._buffer
        ):
            return  # one class only so far: nothing to tell apart
        self._train(max(self.steps, self.warmup - self._steps_done))
        self._trained = True

    def _crops(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``batch`` crops (B, C, c, c) and their labels (B, c, c), each centred on a labelled cell of
        a random buffered frame (alternately a free and an occupied one)."""
        xs, ys = [], []
        c = self.crop
        for k in range(self.batch):
            frame = int(torch.randint(len(self._buffer), (1,), generator=self.gen))
            x, lab = self._buffer[frame]
            h, w = lab.shape
            want = k % 2  # 0: centred on a free cell, 1: on an occupied one (where the frame has one)
            cand = torch.nonzero(lab.reshape(-1) == (1 - want)).squeeze(1)
            if cand.numel() == 0:
                cand = torch.nonzero(lab.reshape(-1) >= 0).squeeze(1)
            if cand.numel() == 0:
                continue
            centre = int(cand[int(torch.randint(cand.numel(), (1,), generator=self.gen))])
            i0 = min(max(centre // w - c // 2, 0), max(h - c, 0))
            j0 = min(max(centre % w - c // 2, 0), max(w - c, 0))
            xc, yc = x[:, i0 : i0 + c, j0 : j0 + c], lab[i0 : i0 + c, j0 : j0 + c]
            if xc.shape[-2:] != (c, c):  # an image smaller than a crop: pad with unlabelled cells
                ph, pw = c - xc.shape[-2], c - xc.shape[-1]
                xc = F.pad(xc, (0, pw, 0, ph))
                yc = F.pad(yc, (0, pw, 0, ph), value=-1)
            xs.append(xc)
            ys.append(yc)
        return torch.stack(xs), torch.stack(ys)

    def _train(self, steps: int) -> None:
        device = self._buffer[-1][0].device
        self.net.to(device)
        if self.opt is None:
            self.opt = torch.optim.Adam(self.net.parameters(), lr=self.lr)
        with torch.inference_mode(False), torch.enable_grad():
            for _ in range(steps):
                x, y = self._crops()
                x = x.clone()  # inference tensors cannot be saved for backward
                z = self.net(x)[:, 0]
                on = y >= 0
                pos, neg = on & (y == 1), on & (y == 0)
                w = torch.zeros_like(z)
                w[pos] = 0.5 / max(int(pos.sum()), 1)
                w[neg] = 0.5 / max(int(neg.sum()), 1)
                loss = (F.binary_cross_entropy_with_logits(z, (y == 1).float(), reduction="none") * w).sum()
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                self.opt.step()
                self._steps_done += 1

    @property
    def reliability(self) -> float:
        """The Platt slope: how much of the logit survives the held-out check (0: none)."""
        return float(self.platt[0])
