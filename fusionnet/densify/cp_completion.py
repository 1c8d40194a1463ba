"""CP tensor factorisation with missing values (CP-WOPT, Acar et al. 2011) for depth completion.

The depth map and the grey image are stacked into an (H, W, 2) tensor ``T`` with weights
``Wt`` (1 where known: every grey pixel, the LiDAR pixels of the depth slice). A rank-R CP
model ``T ~ sum_r a_r o b_r o c_r`` is fitted by minimising the weighted least squares
``0.5 ||Wt * (T - [[A, B, C]])||^2 + 0.5 lambda (||A||^2 + ||B||^2 + ||C||^2)`` with L-BFGS,
in torch (any device). Each slice is standardised first (depth by its observed mean and
standard deviation, grey likewise) so both count equally. For three-mode tensors (the densifier's)
the loss's gradient is written out by hand instead of autograd through ``einsum``: the fully
known grey slice by dense products, the sparse depth slice on its returns only
(:func:`_three_mode_closure`).
"""

from __future__ import annotations

import torch
from torch import nn

from fusionnet.checks import check_number
from fusionnet.densify.nearest import positive_or_nearest
from fusionnet.densify.patches import check_inputs, clean_sparse, half_in_float32
from fusionnet.threads import one_thread


def cp_reconstruct(factors: list[torch.Tensor]) -> torch.Tensor:
    """Full tensor from CP factors ``[(I, R), (J, R), (K, R), ...]``."""
    letters = "abcdefgh"
    spec = ",".join(f"{letters[i]}r" for i in range(len(factors))) + "->" + letters[: len(factors)]
    return torch.einsum(spec, *factors)


def cp_wopt(
    tensor: torch.Tensor,
    weights: torch.Tensor,
    rank: int,
    iters: int = 200,
    reg: float = 0.0,
    seed: int = 0,
    tol: float = 1e-10,
) -> list[torch.Tensor]:
    """Weighted CP factorisation by L-BFGS (CP-WOPT).

    Args:
        tensor: (I, J, K, ...) data; entries with weight 0 are ignored.
        weights: same shape, non-negative (0 = missing).
        rank: R.
        iters: maximum L-BFGS iterations.
        reg: Tikhonov weight ``lambda`` on the factors.
        seed: random initialisation seed.
        tol: tolerance on the change of the loss.

    Returns:
        The factor matrices, one (dim, R) per mode. On the CPU the fit runs on one thread, so
        the result does not depend on ``torch.get_num_threads()``.
    """
    if weights.shape != tensor.shape:
        raise ValueError(f"weights {tuple(weights.shape)} do not match tensor {tuple(tensor.shape)}")
    if rank < 1:
        raise ValueError(f"rank must be >= 1, got {rank}")
    # optimisation needs autograd even when called under no_grad / inference_mode
    with torch.inference_mode(False), torch.enable_grad(), one_thread(tensor.device):
        tensor, weights = tensor.clone(), weights.clone()
        g = torch.Generator(device="cpu").manual_seed(seed)
        scale = (tensor[weights > 0].abs().mean().clamp_min(1e-12) ** (1.0 / tensor.ndim)).item()
        factors = [
            (torch.randn(d, rank, generator=g, dtype=tensor.dtype) * scale / rank ** (0.5 / tensor.ndim))
            .to(tensor.device)
            .requires_grad_(True)
            for d in tensor.shape
        ]
        t = torch.where(weights > 0, tensor, torch.zeros_like(tensor))
        opt = torch.optim.LBFGS(
            factors,
            lr=1,
            max_iter=iters,
            tolerance_grad=1e-12,
            tolerance_change=tol,
            history_size=20,
            line_search_fn="strong_wolfe",
        )
        if tensor.ndim == 3:
            opt.step(_three_mode_closure(t, weights, factors, reg))
        else:

            def closure():
                opt.zero_grad()
                r = weights * (t - cp_reconstruct(factors))
                loss = 0.5 * (r * r).sum()
                if reg:
                    loss = loss + 0.5 * reg * sum((f * f).sum() for f in factors)
                loss.backward()
                return loss

            opt.step(closure)
    return [f.detach() for f in factors]


def _three_mode_closure(t: torch.Tensor, weights: torch.Tensor, factors: list[torch.Tensor], reg: float):
    """The CP-WOPT loss of an (I, J, K) tensor with its gradient by hand (an L-BFGS closure that
    sets ``.grad``), slice by slice along the third mode, instead of autograd through ``einsum``:

    * a slice whose weights are one constant ``w`` (the densifier's grey image) densely, by three
      (I, J) x (J, R) products: ``X_k = A D_k B^T`` with ``D_k = diag(c_k)``, ``G = w^2 (X_k - T_k)``,
      ``dA = G B D_k``, ``dB = G^T A D_k``, ``dc_k = diag(A^T G B)``;
    * the other slices (the sparse depth) on their weighted entries only, ``O(nnz R)``.

    The same loss and gradient as autograd up to rounding (tested)."""
    A, B, C = factors
    dense, sparse = [], []
    for k in range(t.shape[2]):
        w = weights[..., k]
        w0 = w.reshape(-1)[0]
        if bool((w == w0).all()):
            if float(w0) > 0:
                dense.append((k, float(w0) ** 2, t[..., k].contiguous()))
        else:
            sparse.append((k, torch.nonzero(w > 0, as_tuple=True)))
    if sparse:
        ii = torch.cat([ij[0] for _, ij in sparse])
        jj = torch.cat([ij[1] for _, ij in sparse])
        kk = torch.cat([torch.full_like(ij[0], k) for k, ij in sparse])
        w2 = weights[ii, jj, kk].square()
        tv = t[ii, jj, kk]

    @torch.no_grad()
    def closure():
        gA, gB, gC = torch.zeros_like(A), torch.zeros_like(B), torch.zeros_like(C)
        loss = A.new_zeros(())
        for k, w2k, tk in dense:
            ck = C[k]
            r = torch.addmm(tk, A * ck, B.T, alpha=1, beta=-1)  # X_k - T_k
            g = r * w2k if w2k != 1.0 else r
            loss = loss + 0.5 * (g * r).sum()
            gb = g @ B  # (I, R)
            gA += gb * ck
            gB += (g.T @ A) * ck
            gC[k] += (gb * A).sum(0)
        if sparse:
            ab = A.index_select(0, ii) * B.index_select(0, jj)  # (nnz, R)
            cs = C.index_select(0, kk)
            r = (ab * cs).sum(1) - tv
            g = w2 * r
            loss = loss + 0.5 * (g * r).sum()
            gc = g[:, None] * cs
            gA.index_add_(0, ii, gc * B.index_select(0, jj))
            gB.index_add_(0, jj, gc * A.index_select(0, ii))
            gC.index_add_(0, kk, g[:, None] * ab)
        if reg:
            loss = loss + 0.5 * reg * sum((f * f).sum() for f in factors)
            gA, gB, gC = gA + reg * A, gB + reg * B, gC + reg * C
        for f, gr in zip(factors, (gA, gB, gC), strict=True):
            f.grad = gr
        return loss

    return closure


class CPDensifier(nn.Module):
    """Baseline: CP-WOPT completion of the stacked (depth, grey) tensor (no variance). A depth the
    low-rank fit puts at or below 0, or leaves non-finite (L-BFGS diverged: 126,425 of 131,072
    pixels of one frame of development rendering 5), is the nearest return's instead
    (:func:`~fusionnet.densify.nearest.positive_or_nearest`).

    Args:
        rank: CP rank.
        iters: L-BFGS iterations.
        reg: factor regularisation (on standardised data).
        seed: initialisation seed.
    """

    def __init__(self, rank: int = 16, iters: int = 300, reg: float = 1e-2, seed: int = 0):
        super().__init__()
        rank = check_number("rank", rank, low=1, high=4096, integer=True)
        iters = check_number("iters", iters, low=0, high=1_000_000, integer=True)
        reg = check_number("reg", reg, low=0)
        seed = check_number("seed", seed, low=0, integer=True)
        self.rank, self.iters, self.reg, self.seed = rank, iters, reg, seed

    @half_in_float32
    def forward(self, grey: torch.Tensor, sparse_depth: torch.Tensor):
        check_inputs(grey, sparse_depth)
        with one_thread(sparse_depth.device):  # the standardisation too: its last bits steer L-BFGS
            return self._complete(grey, clean_sparse(sparse_depth))

    def _complete(self, grey: torch.Tensor, sparse_depth: torch.Tensor):
        out = torch.zeros_like(sparse_depth)
        for b in range(sparse_depth.shape[0]):  # frames, not pixels
            d, gr = sparse_depth[b, 0], grey[b, 0]
            obs = d > 0
            if not obs.any():
                continue
            dm, ds = d[obs].mean(), d[obs].std().clamp_min(1e-6) if obs.sum() > 1 else d.new_tensor(1.0)
            gm, gs = gr.mean(), gr.std().clamp_min(1e-6)
            T = torch.stack(((d - dm) / ds, (gr - gm) / gs), -1)
            Wt = torch.stack((obs.to(d.dtype), torch.ones_like(gr)), -1)
            f = cp_wopt(T, Wt, self.rank, self.iters, self.reg, self.seed)
            rec = cp_reconstruct(f)[..., 0] * ds + dm
            # where L-BFGS diverged the reconstruction is not finite: such pixels (0 here) take the
            # nearest return below, as those the fit put at or below 0 do
            rec = torch.where(torch.isfinite(rec), rec, torch.zeros_like(rec))
            out[b, 0] = torch.where(obs, d, rec).clamp_min(0)
        return positive_or_nearest(out, sparse_depth), None
