#!/usr/bin/env python
"""Benchmark :class:`fusionnet.Pipeline` per frame: ms per stage (align, densify, memory, image,
fusion) and in total, median and p95 over the frames, printed as a table and written as JSON.

Frames:
  scenario  the built-in scenarios' 512 x 256 test rendering (seed 0), every frame in order with the
            LiDAR-only sweeps between them (the first frame of each sequence is a warm-up, not counted)
  kitti     KITTI object frame 000000 (1224 x 370, HDL-64E), run --repeats times as a static robot

LiDAR-only sweeps between the frames are fed to ``Pipeline.add_sweep`` as they arrive (timed
apart: a robot processes them before the next image). Beside each scenario frame the evaluation's
path (``FrameContext`` + ``ProbabilisticFusion``, the ``fusion:probabilistic`` row of
``fusionnet-eval``) runs on the same frame in the same process, so the ratio pipeline / evaluation
is measured on one machine at one time.

Variants (``--variants``, each timed on the same frames in the same run, so their ratios hold on
any machine):
  default   ``fusionnet.Pipeline()`` as shipped
  previous  the whole image densified (``depth_rows="all"``: the pipeline before it skipped the rows
            above the floor)
  fast      the ``fast`` preset (:func:`fusionnet.pipeline.preset`)
  conv      the online FCN as the image detector (``image_model: conv``; timing only: the shipped
            fusion weights are the k-NN vote's)

Usage: python scripts/bench_pipeline.py [--scenarios 1 2 3 4 5 6] [--repeats 10] [--threads 2]
       [--variants default previous fast conv] [--out outputs/bench_pipeline.json] [--device cpu|cuda]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

from write_docs import commit, machine  # noqa: E402

STAGES = ("align", "densify", "memory", "image", "fusion", "total")


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q)) if values else float("nan")


def make_pipeline(variant: str, camera, extrinsics, h_l, h_c, device):
    """The pipeline of a variant (module doc)."""
    from fusionnet import Pipeline
    from fusionnet.pipeline import preset

    kw = {"default": {}, "fast": preset("fast"),
          "previous": {"depth_rows": "all"}, "conv": {"online": {"image_model": "conv"}}}  # fmt: skip
    return Pipeline(camera, extrinsics, h_l=h_l, h_c=h_c, device=device, **kw[variant])


def scenario_runs(scenarios: list[int], device: str, variants: list[str]) -> tuple[dict, list[float], list[float]]:
    """Per variant the stage times over the scenario frames (all variants on each frame in turn, so a
    change of the machine's load falls on all alike), the evaluation path's times and the sweeps'."""
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    from fusionnet.config import CONFIG_DIR
    from fusionnet.data.sweeps import sweeps_for_frame
    from fusionnet.eval.context import FrameContext, SequenceState
    from fusionnet.pipeline import default_densifier, shipped_fusion
    from fusionnet.train.detectors import Detectors

    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=["method=[fusion_probabilistic]"])
    dm = instantiate(cfg.data.scenes)
    dm.prepare_data()
    stages: dict[str, dict[str, list[float]]] = {v: {s: [] for s in STAGES} for v in variants}
    evaluation: list[float] = []
    sweep_ms: list[float] = []
    for s in scenarios:
        frames = dm.scenario_frames(s, cfg.data.test_seed)
        sweeps = dm.sweeps(s, cfg.data.test_seed)
        method = instantiate(cfg.method.fusion_probabilistic)
        method.models = {"calibrated": shipped_fusion("calibrated"), "safe": shipped_fusion("safe")}
        state, gp = SequenceState(sweeps), default_densifier()
        f0 = frames[0]
        pipes = {v: make_pipeline(v, f0.camera, f0.extrinsics, f0.h_l, f0.h_c, device) for v in variants}
        last = -np.inf
        for k, f in enumerate(frames):
            history = [w for w in sweeps_for_frame(sweeps, last, f)[:-1] if w.frame is None]
            last = f.lidar_time
            for v, pipe in pipes.items():
                between = [pipe.add_sweep(w.points, w.time, w.pose) for w in history]  # as they arrive
                out = pipe.run(f)
                if k == 0:
                    continue  # warm-up: first allocations, first kernel plans
                for name in STAGES:
                    stages[v][name].append(out.ms[name])
                if v == variants[0]:
                    sweep_ms.extend(between)
            t0 = time.perf_counter()
            method.masks(FrameContext(f, {"gp": gp}, Detectors(), sequence=state))
            if k:
                evaluation.append((time.perf_counter() - t0) * 1e3)
        print(f"scenario {s}: {len(frames)} frames", file=sys.stderr)
    return stages, evaluation, sweep_ms


def kitti_runs(repeats: int, device: str, variants: list[str]) -> dict[str, dict[str, list[float]]]:
    from fusionnet.config import shared_data_dir
    from fusionnet.data.readers.kitti import read_kitti_object_frame

    f = read_kitti_object_frame(shared_data_dir() / "kitti_object_3frames/data/object/training", "000000")
    pipes = {v: make_pipeline(v, f.camera, f.extrinsics, 1.73, None, device) for v in variants}
    stages: dict[str, dict[str, list[float]]] = {v: {s: [] for s in STAGES} for v in variants}
    for k in range(repeats + 1):
        for v, pipe in pipes.items():
            out = pipe(f.rgb, f.points, time=0.1 * k)
            if k:
                for name in STAGES:
                    stages[v][name].append(out.ms[name])
    print(f"kitti: {f.rgb.shape[1]}x{f.rgb.shape[0]}, {len(f.points)} points", file=sys.stderr)
    return stages


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, nargs="*", default=[1, 2, 3, 4, 5, 6])
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--variants", nargs="+", default=["default"], choices=["default", "previous", "fast", "conv"])
    ap.add_argument("--out", type=Path, default=ROOT / "outputs" / "bench_pipeline.json")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    rows: dict[str, dict] = {}
    evaluation: list[float] = []
    sweep_ms: list[float] = []
    scen = scenario_runs(a.scenarios, a.device, a.variants) if a.scenarios else None
    kitti = kitti_runs(a.repeats, a.device, a.variants) if a.repeats else None
    for variant in a.variants:
        tag = "" if variant == "default" else f" ({variant})"
        if scen is not None:
            rows[f"scenario 512x256{tag}"] = scen[0][variant]
        if kitti is not None:
            rows[f"kitti 1224x370{tag}"] = kitti[variant]
    if scen is not None:
        evaluation, sweep_ms = scen[1], scen[2]
    print(f"| frames | n | {' | '.join(f'{s} median / p95 (ms)' for s in STAGES)} |")
    print(f"|---|---|{'---|' * len(STAGES)}")
    for name, st in rows.items():
        cells = [f"{statistics.median(st[s]):.0f} / {pct(st[s], 95):.0f}" if st[s] else "-" for s in STAGES]
        print(f"| {name} | {len(st['total'])} | {' | '.join(cells)} |")
    first = rows.get("scenario 512x256" if "default" in a.variants else f"scenario 512x256 ({a.variants[0]})")
    if evaluation and first:
        ratio = [p / e for p, e in zip(first["total"], evaluation, strict=True)]
        print(f"\nevaluation path (fusion:probabilistic row) on the same scenario frames: median "
              f"{statistics.median(evaluation):.0f} ms, p95 {pct(evaluation, 95):.0f} ms; pipeline / evaluation "
              f"median {statistics.median(ratio):.2f}")  # fmt: skip
    if sweep_ms:
        print(f"LiDAR-only sweeps between frames (Pipeline.add_sweep, off the frames' path): {len(sweep_ms)}, "
              f"median {statistics.median(sweep_ms):.0f} ms, p95 {pct(sweep_ms, 95):.0f} ms each")  # fmt: skip
    info = {
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": machine(),
        "commit": commit(),
        "threads": a.threads,
        "device": a.device,
        "stages_ms": rows,
        "evaluation_ms": evaluation,
        "sweep_ms": sweep_ms,
    }
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(info, indent=1))
    print(f"\nwrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
