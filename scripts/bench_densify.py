#!/usr/bin/env python
"""Benchmark the densifiers: ms per frame and peak memory, printed as a table and written as JSON.

Frames:
  kitti    1216 x 352, KITTI object frame 000000, all 64 beams (~4.7 % of pixels have depth)
  vlp16    1024 x 512 equirectangular, a VLP-16 sweep of a synthetic room (paper extrinsics)

Methods: the GP in fp32 and fp64, every baseline, GPyTorch doing the same exact GP on the same
patches (batched per point count, its most favourable batching), and scikit-learn per patch.
Peak memory is the increase of the process' peak RSS while running the method, measured in a
fresh subprocess per (frame, method).

On ``--device cuda`` (or ``auto`` with a GPU) every method but scikit-learn runs on the GPU, timed
between ``torch.cuda.synchronize()`` calls, peak memory from ``torch.cuda.max_memory_allocated``; the
table's header names the device and a frames-per-second column is added.

Usage: python scripts/bench_densify.py [--frames kitti vlp16] [--methods ...] [--repeats 5]
       [--out outputs/bench_densify.json] [--threads 2] [--device cpu|cuda|auto]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch
import torch.nn.functional as F

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

ALL_METHODS = [
    *("gp_fp32", "gp_fp64", "plain_torch", "gpytorch", "sklearn"),
    *("dct", "cp", "guided", "morphological", "nearest"),
]


def make_frame(name: str) -> tuple[torch.Tensor, torch.Tensor]:
    from fusionnet.geometry import VLP16, EquirectangularCamera, Extrinsics, polar_to_cartesian, project_to_depth_map

    if name == "kitti":
        from fusionnet.config import shared_data_dir
        from fusionnet.data.readers.kitti import read_kitti_object_frame

        f = read_kitti_object_frame(shared_data_dir() / "kitti_object_3frames/data/object/training", "000000")
        cam = f.camera.resized(1216, 352)
        sparse = project_to_depth_map(f.points, cam, f.extrinsics)
        grey = F.interpolate(f.grey[None, None], (352, 1216), mode="bilinear", align_corners=False)[0, 0]
        return grey[None, None], sparse[None, None]
    if name == "vlp16":
        beta, gamma = VLP16.scan_angles(torch.float64)
        # a 12 m x 8 m room, walls 2.5 m high, LiDAR at 0.61 m: ranges by ray casting planes
        dirs = polar_to_cartesian(torch.ones_like(beta), beta, gamma)
        t = torch.full_like(beta, math.inf)
        for axis, pos in ((0, 8.0), (0, -4.0), (1, 4.0), (1, -4.0), (2, -0.61), (2, 1.89)):
            d = dirs[..., axis]
            ti = torch.where(d * pos > 0, pos / d, torch.full_like(d, math.inf))
            t = torch.minimum(t, ti)
        pts = (dirs * t[..., None]).reshape(-1, 3)
        cam = EquirectangularCamera(1024, 512)
        sparse = project_to_depth_map(pts, cam, Extrinsics.paper()).float()
        g = torch.Generator().manual_seed(0)
        grey = F.interpolate(torch.rand(1, 1, 64, 128, generator=g), (512, 1024), mode="bilinear")
        return grey, sparse[None, None]
    raise ValueError(f"unknown frame {name!r}")


def device_name(device: torch.device) -> str:
    """The GPU's name, or the CPU's model (from /proc/cpuinfo when there is one)."""
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "cpu"


def resolve_device(arg: str) -> torch.device:
    if arg == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if arg == "cuda" and not torch.cuda.is_available():
        raise SystemExit("--device cuda: no CUDA device is available")
    return torch.device(arg)


def build(method: str, device: torch.device | str = "cpu"):
    """A callable (grey, sparse) -> anything, for the given method, its modules on ``device``."""
    fn = _build(method)
    return fn.to(device) if isinstance(fn, torch.nn.Module) else fn


def _build(method: str):
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    from fusionnet.config import CONFIG_DIR

    def cfg(name):
        with initialize_config_dir(str(CONFIG_DIR / "densifier"), version_base="1.3"):
            return instantiate(compose(name))

    if method in ("gp_fp32", "gp_fp64"):
        gp = cfg("gp")
        return gp.double() if method == "gp_fp64" else gp
    if method in ("dct", "cp", "guided", "morphological", "nearest"):
        return cfg(method)
    if method == "plain_torch":
        return plain_torch_runner(cfg("gp"))
    if method == "gpytorch":
        return gpytorch_runner(cfg("gp"))
    if method == "sklearn":
        return sklearn_runner(cfg("gp"))
    raise ValueError(f"unknown method {method!r}")


def _patches(gp, grey, sparse):
    from fusionnet.densify.patches import gather_patches

    return gather_patches(grey, sparse, gp.patch_size, gp.context)


def _query(gp, pb, idx):
    n = gp.patch_size
    q = torch.arange(n, dtype=pb.x_train.dtype, device=pb.x_train.device)
    qr, qc = q[:, None].expand(n, n).reshape(-1), q[None, :].expand(n, n).reshape(-1)
    base = torch.stack((qr, qc), -1).expand(idx.numel(), -1, -1)
    return torch.cat((base, pb.query_grey[idx][..., None]), -1)


def plain_torch_runner(gp):
    """The same exact GP written plainly in batched torch: every non-empty patch padded to the
    largest window, one kernel matrix, one batched Cholesky and solve (no size buckets, no chunks)."""

    def run(grey, sparse):
        pb = _patches(gp, grey, sparse)
        idx = torch.nonzero(pb.lengths > 0).squeeze(1)
        x, y, lens = pb.x_train[idx], pb.y_train[idx], pb.lengths[idx]
        real = torch.arange(x.shape[1], device=x.device)[None] < lens[:, None]
        m = (y * real).sum(1, keepdim=True) / lens[:, None]
        xq = _query(gp, pb, idx)
        K = gp.kernel(x, x) * (real[:, :, None] & real[:, None, :])
        K = K + torch.diag_embed(torch.where(real, float(gp.noise_var), 1.0))
        Kq = gp.kernel(x, xq) * real[..., None]
        L = torch.linalg.cholesky(K)
        alpha = torch.cholesky_solve(((y - m) * real)[..., None], L)
        mean = m + (Kq.transpose(1, 2) @ alpha)[..., 0]
        v = torch.linalg.solve_triangular(L, Kq, upper=False)
        return mean, float(gp.kernel.outputscale) - (v * v).sum(1)

    return run


def gpytorch_runner(gp):
    import gpytorch

    ls = gp.kernel.lengthscale.detach().double()
    sv = float(gp.kernel.outputscale)
    nv = float(gp.noise_var)

    class Model(gpytorch.models.ExactGP):
        def __init__(self, x, y, lik, batch):
            super().__init__(x, y, lik)
            self.mean_module = gpytorch.means.ZeroMean(batch_shape=batch)
            k = gpytorch.kernels.RBFKernel(ard_num_dims=3, batch_shape=batch)
            k.lengthscale = ls.float().expand(*batch, 1, 3)
            self.covar_module = gpytorch.kernels.ScaleKernel(k, batch_shape=batch)
            self.covar_module.outputscale = torch.full(batch, sv)

        def forward(self, x):
            return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))

    def run(grey, sparse):
        pb = _patches(gp, grey, sparse)
        out = []
        with (
            torch.no_grad(),
            gpytorch.settings.fast_computations(False, False, False),
            gpytorch.settings.max_cholesky_size(10**6),
        ):
            for n in torch.unique(pb.lengths[pb.lengths > 0]).tolist():  # one batched GP per point count
                idx = torch.nonzero(pb.lengths == n).squeeze(1)
                x, y = pb.x_train[idx, :n], pb.y_train[idx, :n]
                m = y.mean(1, keepdim=True)
                batch = torch.Size([idx.numel()])
                lik = gpytorch.likelihoods.GaussianLikelihood(batch_shape=batch)
                lik.noise = torch.full((idx.numel(), 1), nv)
                model = Model(x, y - m, lik, batch).to(x.device)
                model.eval()
                pred = model(_query(gp, pb, idx))
                out.append((pred.mean + m, pred.variance))
        return out

    return run


def sklearn_runner(gp):
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel

    ls = gp.kernel.lengthscale.detach().double().numpy()
    sv, nv = float(gp.kernel.outputscale), float(gp.noise_var)

    def run(grey, sparse):
        pb = _patches(gp, grey.double(), sparse.double())
        idx_all = torch.nonzero(pb.lengths > 0).squeeze(1)
        q = _query(gp, pb, idx_all).numpy()
        for j, p in enumerate(idx_all.tolist()):  # the reference: one patch at a time
            n = int(pb.lengths[p])
            x, y = pb.x_train[p, :n].numpy(), pb.y_train[p, :n].numpy()
            r = GaussianProcessRegressor(ConstantKernel(sv, "fixed") * RBF(ls, "fixed"), alpha=nv, optimizer=None)
            r.fit(x, y - y.mean())
            r.predict(q[j], return_std=True)

    return run


def time_method(method: str, frame: str, repeats: int, device: torch.device | str = "cpu") -> dict:
    device = torch.device(device)
    grey, sparse = make_frame(frame)
    dtype = torch.float64 if method == "gp_fp64" else grey.dtype
    grey, sparse = grey.to(device=device, dtype=dtype), sparse.to(device=device, dtype=dtype)
    fn = build(method, device)
    cuda = device.type == "cuda"
    sync = torch.cuda.synchronize if cuda else (lambda: None)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with torch.inference_mode():
        fn(grey, sparse)  # warm-up
        if cuda:
            torch.cuda.reset_peak_memory_stats(device)
        reps = 1 if method in ("sklearn", "cp", "gpytorch") else repeats
        ts = []
        for _ in range(reps):
            sync()
            t0 = time.perf_counter()
            fn(grey, sparse)
            sync()
            ts.append((time.perf_counter() - t0) * 1e3)
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    peak = torch.cuda.max_memory_allocated(device) / 2**20 if cuda else (rss1 - rss0) / 1024.0
    return {
        "frame": frame,
        "method": method,
        "ms": statistics.median(ts),
        "ms_min": min(ts),
        "repeats": reps,
        "density": float((sparse > 0).float().mean()),
        "peak_mem_mib": peak,
        "size": f"{grey.shape[-1]}x{grey.shape[-2]}",
        "device": str(device),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", nargs="+", default=["kitti", "vlp16"])
    ap.add_argument("--methods", nargs="+", default=ALL_METHODS)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default=str(ROOT / "outputs" / "bench_densify.json"))
    ap.add_argument("--device", default="cpu", choices=("cpu", "cuda", "auto"))
    ap.add_argument("--one", nargs=2, metavar=("METHOD", "FRAME"), help=argparse.SUPPRESS)
    ap.add_argument(
        "--no-keep-freed-memory", action="store_true", help="leave glibc's malloc defaults (see keep_freed_memory)"
    )
    a = ap.parse_args()
    from fusionnet.threads import keep_freed_memory

    torch.set_num_threads(a.threads)
    kept = keep_freed_memory(not a.no_keep_freed_memory)  # as the command-line tools do
    device = resolve_device(a.device)
    if a.one:
        print(json.dumps(time_method(a.one[0], a.one[1], a.repeats, device)))
        return
    name = device_name(device)
    print(
        f"device: {device} ({name}), {a.threads} CPU threads, torch {torch.__version__}, keep_freed_memory {kept}",
        flush=True,
    )
    rows = []
    for frame in a.frames:
        for m in a.methods:
            if m == "sklearn" and device.type != "cpu":
                print(f"  {frame:6s} {m:14s} skipped (CPU only)", flush=True)
                continue
            cmd = [
                sys.executable,
                __file__,
                "--one",
                m,
                frame,
                "--repeats",
                str(a.repeats),
                "--threads",
                str(a.threads),
                "--device",
                str(device),
                *(["--no-keep-freed-memory"] if a.no_keep_freed_memory else []),
            ]
            res = subprocess.run(cmd, capture_output=True, text=True)
            if res.returncode != 0:
                print(f"{frame} {m}: failed\n{res.stderr[-2000:]}", file=sys.stderr)
                continue
            rows.append(json.loads(res.stdout.strip().splitlines()[-1]))
            r = rows[-1]
            print(f"  {frame:6s} {m:14s} {r['ms']:10.1f} ms  peak +{r['peak_mem_mib']:.0f} MiB", flush=True)
    for frame in a.frames:
        ref = {r["method"]: r["ms"] for r in rows if r["frame"] == frame}
        for r in rows:
            if r["frame"] == frame and "gpytorch" in ref:
                r["speedup_vs_gpytorch"] = ref["gpytorch"] / r["ms"]
    fps = device.type != "cpu"  # frames per second on a GPU
    mem = "peak MiB (GPU)" if fps else "peak MiB"
    print(f"\n{device} ({name}), {a.threads} CPU threads\n")
    cols = ["frame", "size", "density", "method", "ms/frame", *(["frames/s"] if fps else []), mem]
    cols.append("x faster than GPyTorch")
    print("| " + " | ".join(cols) + " |\n" + "|---" * len(cols) + "|")
    for r in rows:
        sp = r.get("speedup_vs_gpytorch")
        print(
            f"| {r['frame']} | {r['size']} | {r['density'] * 100:.2f} % | {r['method']} | {r['ms']:.1f} | "
            + (f"{1e3 / r['ms']:.1f} | " if fps else "")
            + f"{r['peak_mem_mib']:.0f} | {'' if sp is None else f'{sp:.1f}'} |"
        )
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"threads": a.threads, "torch": torch.__version__, "device": str(device), "device_name": name}
    out.write_text(json.dumps({**meta, "rows": rows}, indent=2))
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()
