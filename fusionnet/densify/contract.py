"""What every densifier is to the rest of the framework, and what some can do besides.

A densifier is a ``torch.nn.Module`` called as ``module(grey, sparse) -> (depth, variance | None)``
on (B, 1, H, W) tensors (depth in metres, 0 = no return; variance in m^2 or None for methods
without one). That is the whole contract; three optional parts are found by protocol, never by
class:

* :class:`Fittable`: ``fit(grey, sparse, iters=..., max_patches=...)`` fits its settings to a
  frame's input (the evaluation's ``eval.fit_iters``);
* :class:`Detailed`: ``densify(grey, sparse)`` returns a :class:`Densified` with ``prior_mask``
  (where the output is the prior: no data near);
* ``predictive_noise_var``: the variance to add to the returned one for a measurement's predictive
  variance (0 when absent), and ``fill_prior``: the module whose output is its mean (the
  evaluation's ``eval.fill_rows`` scores it alone), None when it has none.

:func:`densified` gives any densifier's output as one :class:`Densified`. A new densifier is a class
that honours the call and a YAML with its ``_target_`` (``configs/densifier/`` or a user config
folder: ``fusionnet.cli.compose.densifier_config``); nothing else names it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import torch


@dataclass
class Densified:
    """One densifier output, the only one (every densifier, :func:`densified`, the cache and the
    Pipeline give this): depth (m), variance (m^2, or None), the predictive noise variance (float),
    where the output is the prior (bool, or None when not known), the time it took (ms, 0 when not
    timed) and the solver's numerical rescues (a GP's :class:`~fusionnet.densify.exact_gp.SolveStats`,
    None for others). Shapes are those of the input: (B, 1, H, W), or (H, W) for one frame."""

    depth: torch.Tensor
    variance: torch.Tensor | None
    noise_var: float
    prior_mask: torch.Tensor | None = None
    ms: float = 0.0
    stats: Any = None


@runtime_checkable
class Fittable(Protocol):
    """A densifier that fits its settings to a frame's input."""

    def fit(
        self, grey: torch.Tensor, sparse_depth: torch.Tensor, iters: int = ..., max_patches: int | None = ...
    ) -> Any: ...


@runtime_checkable
class Detailed(Protocol):
    """A densifier that also says where its output is the prior."""

    def densify(self, grey: torch.Tensor, sparse_depth: torch.Tensor) -> Any: ...


def noise_variance(module) -> float:
    """The densifier's ``predictive_noise_var`` as a float (0 when it has none)."""
    nv = getattr(module, "predictive_noise_var", 0.0)
    return float(nv.detach()) if isinstance(nv, torch.Tensor) else float(nv)


def fill_prior(module):
    """The module whose output is ``module``'s mean (its ``fill_prior``), or None."""
    return getattr(module, "fill_prior", None)


def checked_output(module, out, sparse: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
    """``out`` of ``module(grey, sparse)`` as ``(depth, variance | None)``, or a ValueError naming the
    densifier when it is not a pair of tensors of the input's shape or holds non-finite depths (a
    new densifier's mistake is reported where it is made, not as a shape error deep in scoring)."""
    who = type(module).__name__
    if not (isinstance(out, tuple) and len(out) == 2 and isinstance(out[0], torch.Tensor)):
        raise ValueError(f"densifier {who} must return (depth, variance | None), got {type(out).__name__}")
    depth, var = out
    if var is not None and not isinstance(var, torch.Tensor):
        raise ValueError(f"densifier {who} returned a variance of type {type(var).__name__} (need a tensor or None)")
    if depth.shape != sparse.shape or (var is not None and var.shape != sparse.shape):
        raise ValueError(
            f"densifier {who} returned depth {tuple(depth.shape)} / variance "
            f"{None if var is None else tuple(var.shape)} for an input of {tuple(sparse.shape)}"
        )
    bad = int((~torch.isfinite(depth)).sum())
    if bad:
        raise ValueError(f"densifier {who} returned {bad} non-finite depths of {depth.numel()}")
    return depth, var


def densified(module, grey: torch.Tensor, sparse: torch.Tensor) -> Densified:
    """``module``'s output on (B, 1, H, W) inputs as :class:`Densified` (``densify`` where the module
    is :class:`Detailed`, else its call, checked by :func:`checked_output`)."""
    if isinstance(module, Detailed):
        out = module.densify(grey, sparse)
        depth, var = checked_output(module, (out.depth, out.variance), sparse)
        return Densified(depth, var, out.noise_var, out.prior_mask, stats=out.stats)
    depth, var = checked_output(module, module(grey, sparse), sparse)
    return Densified(depth, var, noise_variance(module))
