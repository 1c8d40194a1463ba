"""Hot ops on every device and in the input's dtype: each densifier, the DCT transforms, CP's
closure and the grid ray casts run on CUDA (skipped without a GPU) and on the CPU in float32 and
float64, keep the input's dtype and device, and on CUDA agree with the CPU."""

import math

import pytest
import torch
from hydra.utils import instantiate

from fusionnet.cli.compose import compose_option
from fusionnet.densify.dct import block_order, dct2, dct2_blocked, idct2_blocked
from fusionnet.ogm import GridSpec, lidar_grid
from fusionnet.ogm.grid import OCCUPIED, visibility_cut

CUDA = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
DEVICES = ["cpu", pytest.param("cuda", marks=CUDA)]
DENSIFIERS = ["gp", "gp_kitti", "dct", "cp", "morphological", "nearest", "guided"]


def _inputs(dtype, device, H=48, W=80):
    g = torch.Generator().manual_seed(0)
    r = torch.arange(H, dtype=torch.float64)[:, None]
    c = torch.arange(W, dtype=torch.float64)[None]
    depth = 4 + 3 * torch.sin(c / 17) + r / 20 + (c > 50) * 6.0  # a smooth surface and a depth edge
    grey = (0.4 + 0.1 * torch.cos(r / 7) + 0.3 * (c > 50) + 0.02 * torch.rand(H, W, generator=g)).clamp(0, 1)
    sparse = torch.zeros(H, W, dtype=torch.float64)
    sparse[::4] = depth[::4] * (torch.rand(H // 4, W, generator=g) < 0.7)
    return (grey[None, None].to(dtype=dtype, device=device), sparse[None, None].to(dtype=dtype, device=device))


def _module(name, dtype, device):
    mod = instantiate(compose_option("densifier", name))
    if name == "cp":
        mod.iters = 30  # the dtype / device path, not the fit
    return mod.to(dtype=dtype, device=device) if isinstance(mod, torch.nn.Module) else mod


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("name", DENSIFIERS)
def test_densifier_keeps_dtype_and_device(name, dtype, device):
    grey, sparse = _inputs(dtype, device)
    with torch.inference_mode():
        depth, var = _module(name, dtype, device)(grey, sparse)
    for t in (depth,) if var is None else (depth, var):
        assert t.dtype == dtype and t.device.type == device and t.shape == grey.shape
        assert bool(torch.isfinite(t).all())
    assert float(depth.min()) >= 0


@CUDA
@pytest.mark.parametrize("name", [n for n in DENSIFIERS if n != "cp"])  # CP's L-BFGS path differs by rounding
def test_densifier_on_cuda_agrees_with_cpu(name):
    outs = {}
    for device in ("cpu", "cuda"):
        grey, sparse = _inputs(torch.float64, device)
        with torch.inference_mode():
            outs[device] = [None if t is None else t.cpu() for t in _module(name, torch.float64, device)(grey, sparse)]
    for a, b in zip(outs["cpu"], outs["cuda"], strict=True):
        assert (a is None) == (b is None)
        if a is not None:
            torch.testing.assert_close(b, a, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_blocked_dct_keeps_dtype_and_device(dtype, device):
    x = torch.randn(2, 9, 12, dtype=torch.float64)
    y = dct2_blocked(x.to(dtype=dtype, device=device))
    assert y.dtype == dtype and y.device.type == device
    ref = dct2(x)[..., block_order(9), :][..., block_order(12)]
    tol = 1e-4 if dtype == torch.float32 else 1e-12
    assert float((y.double().cpu() - ref).abs().max()) < tol
    assert float((idct2_blocked(y).double().cpu() - x).abs().max()) < tol


@pytest.mark.parametrize("device", DEVICES)
def test_cp_closure_on_device(device):
    from fusionnet.densify.cp_completion import _three_mode_closure

    g = torch.Generator().manual_seed(5)
    T = torch.randn(6, 7, 2, generator=g, dtype=torch.float64)
    W = torch.ones_like(T)
    W[..., 0] = (torch.rand(6, 7, generator=g) < 0.5).double()
    fs = [torch.randn(d, 3, generator=g, dtype=torch.float64) for d in T.shape]
    ref = [f.clone() for f in fs]
    loss_ref = float(_three_mode_closure(T, W, ref, 0.1)())
    dev = [f.to(device) for f in fs]
    loss = float(_three_mode_closure(T.to(device), W.to(device), dev, 0.1)())
    assert math.isclose(loss, loss_ref, rel_tol=1e-12)
    for a, b in zip(dev, ref, strict=True):
        assert a.grad.device.type == device
        torch.testing.assert_close(a.grad.cpu(), b.grad, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("device", DEVICES)
def test_grids_on_device(device):
    """The LiDAR grid (free-space rays) and the visibility cut on a device against the CPU: the
    same states, up to a few cells where a sample falls on a cell border and the device rounds
    differently (fused multiply-add)."""
    g = torch.Generator().manual_seed(2)
    ang = torch.rand(3000, generator=g) * 2 * math.pi
    rng = 1 + 8 * torch.rand(3000, generator=g)
    z = torch.where(torch.rand(3000, generator=g) < 0.2, torch.zeros(3000), torch.full((3000,), -0.61))
    pts = torch.stack((rng * torch.cos(ang), rng * torch.sin(ang), z), 1)
    spec = GridSpec(0.1, 20.0)
    cpu = lidar_grid(pts, 0.61, spec)
    dev = lidar_grid(pts.to(device), 0.61, spec)
    assert dev.device.type == device and dev.dtype == cpu.dtype
    assert int((dev.cpu() != cpu).sum()) <= 0.002 * cpu.numel()
    assert bool((cpu == OCCUPIED).any())
    cut = visibility_cut(cpu.to(device), spec)
    assert cut.device.type == device
    assert torch.equal(cut.cpu(), visibility_cut(cpu, spec))


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_predictive_interval_keeps_dtype_and_device(dtype, device):
    from fusionnet.eval.holdout.inner import predictive_interval
    from fusionnet.metrics.intervals import LEVEL2, StudentTIntervals

    grey, sparse = _inputs(dtype, device)
    fit = StudentTIntervals(0.05, 1.8, "inner_q68", 1.0)
    depth, lo, hi = predictive_interval(_module("gp_kitti", dtype, device), grey, sparse, fit, LEVEL2, 1.3)
    for t in (depth, lo, hi):
        assert t.dtype == dtype and t.device.type == device and t.shape == grey.shape
    assert bool((lo <= depth).all() and (depth <= hi).all())
