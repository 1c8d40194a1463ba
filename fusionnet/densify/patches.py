"""Tiling an image into n x n patches with context windows, and gathering their LiDAR pixels.

All ops are vectorised over batch and patches (``unfold`` + one sort); no Python loop over
patches or pixels.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import torch
import torch.nn.functional as F


@dataclass
class PatchBatch:
    """Training sets of all patches of a batch of frames.

    Attributes:
        x_train: (P, N, 3) ``(row, col, grey)`` of observed pixels in each context window,
            rows/cols relative to the patch's top-left pixel, padded to N = max count.
        y_train: (P, N) their depths (0 in padding).
        lengths: (P,) number of observed pixels per window.
        query_grey: (P, n * n) grey level of each patch pixel (row-major).
        grid: (Gh, Gw) patches per frame; P = B * Gh * Gw.
        shape: (B, H, W) of the input.
    """

    x_train: torch.Tensor
    y_train: torch.Tensor
    lengths: torch.Tensor
    query_grey: torch.Tensor
    grid: tuple[int, int]
    shape: tuple[int, int, int]
    patch_size: int


def check_inputs(grey: torch.Tensor, sparse: torch.Tensor) -> None:
    """Shape/dtype checks shared by every densifier (``grey``, ``sparse`` both (B, 1, H, W))."""
    for name, t in (("grey", grey), ("sparse_depth", sparse)):
        if not isinstance(t, torch.Tensor):
            raise TypeError(f"{name} must be a torch.Tensor, got {type(t).__name__}")
        if t.ndim != 4 or t.shape[1] != 1:
            raise ValueError(f"{name} must have shape (B, 1, H, W), got {tuple(t.shape)}")
        if not t.is_floating_point():
            raise ValueError(f"{name} must be floating point, got {t.dtype}")
    if grey.shape != sparse.shape:
        raise ValueError(f"grey {tuple(grey.shape)} and sparse_depth {tuple(sparse.shape)} differ in shape")
    if grey.numel() == 0:
        raise ValueError(f"grey and sparse_depth are empty (shape {tuple(grey.shape)}): nothing to densify")
    if not _all_finite(grey):
        raise ValueError("grey contains NaN or inf")
    if (sparse < 0).any():
        raise ValueError("sparse_depth has negative values (0 marks missing, depths are positive)")
    far = int((torch.isfinite(sparse) & (sparse > MAX_DEPTH)).sum())
    if far:
        raise ValueError(f"sparse_depth has {far} pixels beyond {MAX_DEPTH:g} m (no sensor measures that far)")


MAX_DEPTH = 1e5
HALF = (torch.float16, torch.bfloat16)


def half_in_float32(method):
    """Decorator for ``forward(self, grey, sparse_depth)`` of a densifier: float16 / bfloat16 inputs
    are computed in float32 (the solvers and FFTs have no half kernels, and half overflows the
    squared depths) and every tensor of the result is returned in the input dtype (saturated at its
    largest finite value: a float16 variance above 65504 m^2 reads 65504)."""

    @functools.wraps(method)
    def wrapper(self, grey, sparse_depth, *args, **kwargs):
        if not isinstance(grey, torch.Tensor) or grey.dtype not in HALF:
            return method(self, grey, sparse_depth, *args, **kwargs)
        dtype = grey.dtype
        if isinstance(sparse_depth, torch.Tensor) and sparse_depth.dtype != dtype:
            raise ValueError(f"grey is {dtype} but sparse_depth is {sparse_depth.dtype}")
        out = method(self, grey.float(), sparse_depth.float(), *args, **kwargs)
        return _cast(out, dtype)

    return wrapper


def _cast(out, dtype):
    if isinstance(out, torch.Tensor):
        if not out.is_floating_point():
            return out
        top = torch.finfo(dtype).max  # beyond the half range a value saturates, never becomes inf
        return out.clamp(-top, top).to(dtype)
    if isinstance(out, tuple):
        return tuple(_cast(o, dtype) for o in out)
    if dataclasses.is_dataclass(out):
        return dataclasses.replace(out, **{f.name: _cast(getattr(out, f.name), dtype) for f in dataclasses.fields(out)})
    return out


def _all_finite(t: torch.Tensor) -> bool:
    """Fast path: a finite sum means every element is finite; otherwise check element-wise."""
    if bool(torch.isfinite(t.sum())):
        return True
    return bool(torch.isfinite(t).all())


def clean_sparse(sparse: torch.Tensor) -> torch.Tensor:
    """NaN/inf depths are treated as missing (documented): replaced by 0."""
    if _all_finite(sparse):
        return sparse
    return torch.where(torch.isfinite(sparse), sparse, torch.zeros((), dtype=sparse.dtype, device=sparse.device))


def gather_patches(
    grey: torch.Tensor,
    sparse: torch.Tensor,
    patch_size: int = 16,
    context: int | None = None,
    max_points: int | None = None,
    observed: torch.Tensor | None = None,
) -> PatchBatch:
    """Cut (B, 1, H, W) inputs into patches and collect each context window's observed pixels.

    Args:
        grey: (B, 1, H, W) in [0, 1].
        sparse: (B, 1, H, W) depth, 0 = missing.
        patch_size: n.
        context: extra pixels on every side of a patch (default n // 2).
        max_points: keep at most this many observed pixels per window, chosen as the ones
            nearest the patch centre (None: keep all).
    """
    n = int(patch_size)
    c = n // 2 if context is None else int(context)
    B, _, H, W = grey.shape
    gh, gw = -(-H // n), -(-W // n)
    ph, pw = gh * n - H, gw * n - W
    g = F.pad(grey, (0, pw, 0, ph), mode="replicate")
    s = F.pad(sparse, (0, pw, 0, ph))
    gc = F.pad(g, (c, c, c, c), mode="replicate")
    sc = F.pad(s, (c, c, c, c))
    oc = None
    if observed is not None:  # which pixels are data, when values may be <= 0 (log-depth residuals)
        oc = F.pad(F.pad(observed.to(grey.dtype), (0, pw, 0, ph)), (c, c, c, c))
    q_g = g.unfold(2, n, n).unfold(3, n, n).reshape(-1, n * n)
    x, y, lengths = _observed_in_windows(gc, sc, oc, n, c, (gh, gw))
    if max_points is not None and lengths.numel() and int(lengths.max()) > int(max_points):
        x, y, lengths = _nearest_in_windows(gc, sc, oc, n, c, int(max_points))
    return PatchBatch(x, y, lengths, q_g, (gh, gw), (B, H, W), n)


def _observed_in_windows(gc, sc, oc, n: int, c: int, grid: tuple[int, int]):
    """Every context window's observed pixels, in row-major order within the window, as padded
    ``x`` (P, N, 3) = (row, col relative to the patch, grey), ``y`` (P, N) and ``lengths`` (P,).

    Works from the observed pixels (each lies in a few windows) rather than from every window's
    k x k pixels, so its cost follows the number of returns, not the image size.
    """
    gh, gw = grid
    k = n + 2 * c
    dev, dt = sc.device, sc.dtype
    B, _, Hc, Wc = sc.shape
    obs = (sc[:, 0] > 0) if oc is None else (oc[:, 0] > 0.5)
    b, r, q = torch.nonzero(obs, as_tuple=True)
    span = -(-k // n)  # windows per axis a pixel can lie in
    di = torch.arange(span, device=dev)
    wi = (r // n)[:, None] - di[None]  # (M, span) candidate window rows
    wj = (q // n)[:, None] - di[None]
    ok_i = (wi >= 0) & (wi < gh) & (r[:, None] - wi * n < k)
    ok_j = (wj >= 0) & (wj < gw) & (q[:, None] - wj * n < k)
    pair = ok_i[:, :, None] & ok_j[:, None, :]  # (M, span, span)
    m, a, bb = torch.nonzero(pair, as_tuple=True)
    ii, jj = wi[m, a], wj[m, bb]
    lr, lc = r[m] - ii * n, q[m] - jj * n  # position inside the window
    win = (b[m] * gh + ii) * gw + jj
    key, order = torch.sort(win * (k * k) + lr * k + lc)  # window, then row-major: the old order
    win, m, lr, lc = win[order], m[order], lr[order], lc[order]
    P = B * gh * gw
    lengths = torch.bincount(win, minlength=P)
    nmax = int(lengths.max()) if lengths.numel() else 0
    start = torch.cumsum(lengths, 0) - lengths
    slot = torch.arange(win.numel(), device=dev) - start[win]
    pix = b[m] * (Hc * Wc) + r[m] * Wc + q[m]
    x = torch.zeros(P, nmax, 3, dtype=dt, device=dev)
    y = torch.zeros(P, nmax, dtype=dt, device=dev)
    x[win, slot] = torch.stack(((lr - c).to(dt), (lc - c).to(dt), gc.reshape(-1)[pix]), -1)
    y[win, slot] = sc.reshape(-1)[pix]
    return x, y, lengths


def _nearest_in_windows(gc, sc, oc, n: int, c: int, max_points: int):
    """As :func:`_observed_in_windows`, keeping at most ``max_points`` per window: those nearest the
    patch centre (ties in row-major order)."""
    k = n + 2 * c
    dev, dt = sc.device, sc.dtype
    win_d = sc.unfold(2, k, n).unfold(3, k, n).reshape(-1, k * k)  # (P, k*k)
    win_g = gc.unfold(2, k, n).unfold(3, k, n).reshape(-1, k * k)
    obs = win_d > 0 if oc is None else oc.unfold(2, k, n).unfold(3, k, n).reshape(-1, k * k) > 0.5
    off = torch.arange(k, device=dev, dtype=dt) - c
    rr = off[:, None].expand(k, k).reshape(-1)
    cc = off[None, :].expand(k, k).reshape(-1)
    lengths = obs.sum(1)
    centre = (n - 1) / 2
    dist = (rr - centre) ** 2 + (cc - centre) ** 2
    key = torch.where(obs, dist[None].expand_as(win_d), torch.full_like(win_d, float("inf")))
    lengths = lengths.clamp(max=max_points)
    nmax = int(lengths.max()) if lengths.numel() else 0
    idx = torch.argsort(key, dim=1, stable=True)[:, :nmax]
    x = torch.stack((rr[idx], cc[idx], torch.gather(win_g, 1, idx)), -1)
    y = torch.gather(win_d, 1, idx)
    real = torch.arange(nmax, device=dev)[None] < lengths[:, None]
    y = torch.where(real, y, torch.zeros((), dtype=dt, device=dev))
    x = torch.where(real[..., None], x, torch.zeros((), dtype=dt, device=dev))
    return x, y, lengths


def tile(image: torch.Tensor, n: int) -> torch.Tensor:
    """(B, 1, H, W) -> (P, n * n) per-patch pixel values (replicate-padded to whole patches, the
    layout of ``PatchBatch.query_grey``); :func:`untile` is its inverse."""
    B, _, H, W = image.shape
    gh, gw = -(-H // n), -(-W // n)
    g = F.pad(image, (0, gw * n - W, 0, gh * n - H), mode="replicate")
    return g.unfold(2, n, n).unfold(3, n, n).reshape(-1, n * n)


def untile(values: torch.Tensor, batch: PatchBatch) -> torch.Tensor:
    """(P, n * n) per-patch values -> (B, 1, H, W) image."""
    B, H, W = batch.shape
    gh, gw = batch.grid
    n = batch.patch_size
    img = values.reshape(B, gh, gw, n, n).permute(0, 1, 3, 2, 4).reshape(B, 1, gh * n, gw * n)
    return img[..., :H, :W]


def patch_flags_image(flags: torch.Tensor, batch: PatchBatch) -> torch.Tensor:
    """(P,) per-patch booleans -> (B, 1, H, W) image (each patch's flag on its n x n pixels): the
    :func:`untile` of the flags repeated over each patch, without building that (P, n * n) tensor."""
    B, H, W = batch.shape
    gh, gw = batch.grid
    n = batch.patch_size
    img = flags.view(B, 1, gh, gw).repeat_interleave(n, 2).repeat_interleave(n, 3)
    return img[..., :H, :W]


def _clamp_with_shift(mu, var, lo, hi) -> tuple[torch.Tensor, torch.Tensor]:
    """``mu`` clamped to ``[lo, hi]`` (broadcast) and ``var`` plus the squared shift (one product and
    sum instead of a power and an add)."""
    clamped = torch.minimum(torch.maximum(mu, lo), hi)
    shift = mu - clamped
    return clamped, torch.addcmul(var, shift, shift)


def fill_from_neighbours(values: torch.Tensor, known: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
    """Fill unknown entries of a per-patch scalar (P,) on the (B, Gh, Gw) patch grid with the mean of
    the nearest known patches (growing 3x3 neighbourhoods). Frames with no known patch get 0."""
    gh, gw = grid
    v = torch.where(known, values, torch.zeros_like(values)).reshape(-1, 1, gh, gw)
    k = known.to(values.dtype).reshape(-1, 1, gh, gw)
    out = v.clone()
    have = k.clone()
    ones = torch.ones(1, 1, 3, 3, dtype=values.dtype, device=values.device)
    for _ in range(gh + gw):  # iterations of a growing front, each one vectorised over the grid
        if bool((have > 0).all()):
            break
        s = F.conv2d(out * have, ones, padding=1)
        cnt = F.conv2d(have, ones, padding=1)
        new = (have == 0) & (cnt > 0)
        out = torch.where(new, s / cnt.clamp_min(1), out)
        have = torch.where(new, torch.ones_like(have), have)
    return out.reshape(-1)


def clamp_to_window_range(mu, var, pb: PatchBatch, has) -> tuple[torch.Tensor, torch.Tensor]:
    """Keep each patch's posterior mean within the range of its window's data (in the GP's space):
    an interpolating GP far from data or across a depth edge can otherwise overshoot to negative or
    far-away depths (KITTI 000000: down to -62 m). The shift moved enters the variance."""
    real = torch.arange(pb.y_train.shape[1], device=mu.device)[None] < pb.lengths[:, None]
    big = torch.finfo(mu.dtype).max
    lo = torch.where(real, pb.y_train, big).amin(1, keepdim=True)
    hi = torch.where(real, pb.y_train, -big).amax(1, keepdim=True)
    lo = torch.where(has[:, None], lo, torch.full_like(lo, -big))
    hi = torch.where(has[:, None], hi, torch.full_like(hi, big))
    return _clamp_with_shift(mu, var, lo, hi)


def clamp_to_frame_range(mu, var, pb: PatchBatch, has) -> tuple[torch.Tensor, torch.Tensor]:
    """Keep every patch's posterior mean within the range of its *frame's* data (for the fill mean,
    which legitimately leaves a window's range where it bridges a gap, but must never go below the
    nearest or past the farthest return: smoothing overshoot at depth edges). The shift enters the
    variance. Frames without data are left as they are."""
    B = pb.shape[0]
    big = torch.finfo(mu.dtype).max
    real = torch.arange(pb.y_train.shape[1], device=mu.device)[None] < pb.lengths[:, None]
    lo = torch.where(real, pb.y_train, big).amin(1).view(B, -1).amin(1)
    hi = torch.where(real, pb.y_train, -big).amax(1).view(B, -1).amax(1)
    any_data = has.view(B, -1).any(1)
    lo = torch.where(any_data, lo, torch.full_like(lo, -big)).repeat_interleave(mu.shape[0] // B)[:, None]
    hi = torch.where(any_data, hi, torch.full_like(hi, big)).repeat_interleave(mu.shape[0] // B)[:, None]
    return _clamp_with_shift(mu, var, lo, hi)


CHUNK_BUDGET = 360_000
"""Kernel-matrix entries (patches x N^2) per solved chunk: chunks of the small windows of a sparse
frame hold up to ``chunk_size`` patches, those of dense windows fewer (KITTI, 2 threads: 16-beam
input fastest with 128 patches, 64-beam with 16)."""


def chunk_spans(lengths: list[int], chunk_size: int, budget: int = CHUNK_BUDGET) -> list[tuple[int, int]]:
    """``(start, stop)`` chunks over patches sorted by ascending point count: at most
    ``chunk_size`` patches and about ``budget`` kernel entries each (at least 8 patches).

    >>> chunk_spans([2] * 20 + [100] * 20, 16, budget=100_000)
    [(0, 16), (16, 26), (26, 36), (36, 40)]
    """
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
        raise ValueError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
    spans, start, total = [], 0, len(lengths)
    while start < total:
        n_big = max(lengths[min(start + chunk_size, total) - 1], 1)
        size = max(min(chunk_size, 8), min(chunk_size, budget // (n_big * n_big)))
        spans.append((start, min(start + size, total)))
        start += size
    return spans
