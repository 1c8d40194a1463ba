"""CP tensor factorisation with missing values (CP-WOPT, Acar et al. 2011) for depth completion.

The depth map and the grey image are stacked into an (H, W, 2) tensor ``T`` with weights
``Wt`` (1 where known: every grey pixel, the LiDAR pixels of the depth slice). A rank-R CP
model ``T ~ sum_r a_r o b_r o c_r`` is fitted by minimising the weighted least squares
``0.5 ||Wt * (T - [[A, B, C]])||^2 + 0.5 lambda (||A||^2 + ||B||^2 + ||C||^2)`` with L-BFGS,
in torch (any device). Each slice is standardised first (depth by its observed mean and
standard deviation, grey likewise) so both count equally. For three-mode tensors (the densifier's)
the loss's gradient is written out as batched matrix products instead of autograd through
``einsum``: 4.6x faster on a 512 x 256 scenario frame (~0.6 s instead of ~2.8 s, 150 iterations).
"""

from __future__ import annotations

import torch
from torch import nn

from fusionnet.densify.patches import check_inputs, clean_sparse
from fusionnet.densify.threads import one_thread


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
    sets ``.grad``): every term is a batched (K, I, J) x (J, R) product, ~10x faster than autograd
    through ``einsum``, the same loss and gradient up to rounding. Slices are kept mode-3 first."""
    tk = t.permute(2, 0, 1).contiguous()  # (K, I, J)
    w2 = weights.permute(2, 0, 1).square().contiguous()  # d/dX of 0.5 ||W (T - X)||^2 is W^2 (X - T)
    A, B, C = factors

    @torch.no_grad()
    def closure():
        AC = A[None] * C[:, None, :]  # (K, I, R)
        r = AC @ B.T - tk  # (K, I, J): X - T
        G = w2 * r  # the loss's gradient w.r.t. X
        loss = 0.5 * (G * r).sum()
        GB = G @ B  # (K, I, R)
        gA = (GB * C[:, None, :]).sum(0)
        gB = (G.transpose(1, 2) @ A * C[:, None, :]).sum(0)
        gC = (GB * A[None]).sum(1)
        if reg:
            loss = loss + 0.5 * reg * sum((f * f).sum() for f in factors)
            gA, gB, gC = gA + reg * A, gB + reg * B, gC + reg * C
        for f, g in zip(factors, (gA, gB, gC), strict=True):
            f.grad = g
        return loss

    return closure


class CPDensifier(nn.Module):
    """Baseline: CP-WOPT completion of the stacked (depth, grey) tensor (no variance).

    Args:
        rank: CP rank.
        iters: L-BFGS iterations.
        reg: factor regularisation (on standardised data).
        seed: initialisation seed.
    """

    def __init__(self, rank: int = 16, iters: int = 300, reg: float = 1e-2, seed: int = 0):
        super().__init__()
        self.rank, self.iters, self.reg, self.seed = rank, iters, reg, seed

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
            out[b, 0] = torch.where(obs, d, rec).clamp_min(0)
        return out, None
