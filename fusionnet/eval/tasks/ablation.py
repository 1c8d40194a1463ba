"""Kernel ablation (``fusionnet-eval experiment=kernel_ablation``): GP kernels x prior mean x depth
space, scored by the beam hold-out on the shipped real sets and on the built-in scenarios' test
rendering; one row per (dataset, variant), a Markdown table and a calibration plot. Columns
``nll_cal`` / ``cov1_cal`` / ``cov2_cal``: the same predictions with Student-t intervals fitted on
the other frames' scored returns (``calibration = frame``; one-frame sets: the other image sectors',
``sector``), without the frames' input reference scales (``eval.interval_adaptive``), so that each
variant is densified once per frame: which variances calibrate, not only how they come out."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
import torch

from fusionnet.checks import check_number
from fusionnet.eval.holdout.intervals import check_range_power, pooled
from fusionnet.eval.holdout.task import RunIntervals, evaluate_holdout
from fusionnet.eval.tables import markdown_table
from fusionnet.eval.tasks.common import Log, write_results
from fusionnet.viz.images import save_rgb

if TYPE_CHECKING:
    from fusionnet.eval.parts import EvalParts

COLUMNS = (
    *("dataset", "kernel", "mean", "space", "noise"),
    *("mae", "rmse", "nll", "cov1", "cov2", "ause", "ms", "n_points"),
    *("calibration", "nll_cal", "cov1_cal", "cov2_cal"),
)
LEVELS = np.linspace(0.05, 0.99, 40)


ABLATION_MEANS = {"constant": ("constant",), "zero": ("zero",), "plane": ("plane",), "fill": ("fill_guided",),
                  "dct": ("fill_dct", "densifier.mean.prior.s=300.0")}  # fmt: skip
"""The ablation's mean names -> ``densifier/mean`` option (and settings)."""


def gp_variant(kernel: str, mean: str, space: str, noise: str = "gaussian") -> tuple[str, ...]:
    """The Hydra overrides that turn the paper's GP (``densifier=gp``) into a variant, its parts swapped
    by config group: ``densifier/kernel=<kernel>``, prior ``mean`` (``constant``, ``zero``, ``plane``,
    ``fill``: the guided fill, or ``dct``: robust DCT smoothing at 1/4 resolution, as ``gp_robust``)
    in ``linear`` or ``log`` depth (log: noise and signal scales in log units), with ``gaussian`` or
    ``student_t`` noise at the paper's ``sigma_n``. Built by ``EvalParts.densifier("gp", overrides)``."""
    if mean not in ABLATION_MEANS:
        raise ValueError(f"unknown prior mean {mean!r}; known: {sorted(ABLATION_MEANS)}")
    if space not in ("linear", "log"):
        raise ValueError(f"unknown depth space {space!r}; use linear or log")
    if noise not in ("gaussian", "student_t"):
        raise ValueError(f"unknown noise model {noise!r}; use gaussian or student_t")
    option, *settings = ABLATION_MEANS[mean]
    over = [f"densifier/kernel={kernel}", f"densifier/mean={option}", f"densifier/likelihood={noise}", *settings]
    if space == "log":
        over += ["densifier.log_depth=true", "densifier.kernel.outputscale=0.05"]
    sigma = ("0.02", "0.005") if space == "log" else ("0.06", "0.03")  # the paper's sigma_n for either noise
    over += [f"densifier.likelihood.noise_std={sigma[0]}", f"densifier.likelihood.noise_floor={sigma[1]}"]
    return tuple(over)


def coverage_curve(z: torch.Tensor) -> np.ndarray:
    """Empirical coverage of the central intervals of nominal probability ``LEVELS``."""
    q = torch.distributions.Normal(0.0, 1.0).icdf(torch.tensor((1 + LEVELS) / 2))
    a = z.abs().double()
    return np.array([float((a <= qq).double().mean()) for qq in q])


def calibration_plot(path: Path, curves: dict[str, np.ndarray], size: int = 480) -> Path:
    """Empirical vs nominal coverage, one line per variant (the diagonal is perfect calibration);
    the legend sits in columns to the right of the plot, however many variants there are."""
    m, row_h, col_w = 40, 13, 250
    per_col = max((size - 2 * m) // row_h, 1)
    n_cols = max(-(-len(curves) // per_col), 1)
    img = np.full((size, size + n_cols * col_w, 3), 255, np.uint8)

    def px(x, y):
        return int(m + x * (size - 2 * m)), int(size - m - y * (size - 2 * m))

    cv2.rectangle(img, px(0, 0), px(1, 1), (0, 0, 0), 1)
    cv2.line(img, px(0, 0), px(1, 1), (150, 150, 150), 1, cv2.LINE_AA)
    for t in (0.0, 0.5, 1.0):  # ticks on both axes
        x0, y0 = px(t, 0)
        cv2.putText(img, f"{t:g}", (x0 - 6, y0 + 14), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1, cv2.LINE_AA)
        x1, y1 = px(0, t)
        cv2.putText(img, f"{t:g}", (x1 - 22, y1 + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1, cv2.LINE_AA)
    rng = np.random.default_rng(0)
    for i, (name, c) in enumerate(curves.items()):
        col = tuple(int(v) for v in rng.integers(0, 200, 3))
        pts = np.array([px(x, y) for x, y in zip(LEVELS, c, strict=True)], np.int32)
        cv2.polylines(img, [pts], False, col, 1, cv2.LINE_AA)
        lx, ly = size + (i // per_col) * col_w, m + row_h * (i % per_col) + 4
        cv2.line(img, (lx, ly - 4), (lx + 18, ly - 4), col, 2, cv2.LINE_AA)
        cv2.putText(img, name, (lx + 24, ly), cv2.FONT_HERSHEY_SIMPLEX, 0.35, col, 1, cv2.LINE_AA)
    cv2.putText(img, "nominal coverage", (size // 2 - 50, size - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    cv2.putText(img, "empirical coverage", (2, m - 16), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    return save_rgb(path, img)


class KernelAblation:
    """Every (kernel, mean, space, noise) of the grid on every dataset of ``datasets`` (data options,
    or ``scenarios``: ``scenario_frames`` test frames per scenario); ``results.json`` / ``results.md``
    are rewritten after each dataset (marked partial until the last). Built from
    ``configs/task/kernel_ablation.yaml`` (``experiment=kernel_ablation``)."""

    def __init__(
        self,
        *,
        datasets: Sequence[str],
        scenario_frames: int,
        kernels: Sequence[str],
        means: Sequence[str],
        noise_models: Sequence[str],
        depth_spaces: Sequence[str],
        range_power: float,
    ):
        for name, v in (("datasets", datasets), ("kernels", kernels), ("means", means),
                        ("noise_models", noise_models), ("depth_spaces", depth_spaces)):  # fmt: skip
            if not v:
                raise ValueError(f"ablation.{name} is empty")
        self.datasets = [str(d) for d in datasets]
        self.scenario_frames = check_number("ablation.scenario_frames", scenario_frames, 1, integer=True)
        self.range_power = check_range_power(range_power)
        self.variants = {
            f"{k}/{m}/{s}/{n}": (str(k), str(m), str(s), str(n))
            for k in kernels
            for m in means
            for s in depth_spaces
            for n in noise_models
        }

    def run(self, parts: EvalParts, out_dir: Path, log: Log) -> dict:
        variants = {name: parts.need("densifier")("gp", gp_variant(*v)) for name, v in self.variants.items()}
        datasets = self.datasets
        rows: list[dict] = []
        curves: dict[str, list] = {}
        for name in datasets:
            frames, protocol = parts.need("dataset_frames")(name, self.scenario_frames)
            scored: dict = {}
            unit = "frame" if len(frames) > 1 else "sector"  # Student-t intervals from the other frames / sectors
            iv = RunIntervals(calibration=unit, range_power=self.range_power)
            per_frame = evaluate_holdout(frames, variants, protocol, name, iv, scored)
            for v in variants:
                mine = [r for r in per_frame if r["densifier"] == v and r["intervals"] == "model" and "error" not in r]
                if mine:
                    k, m, s, n = v.split("/")
                    row = {"dataset": name, "kernel": k, "mean": m, "space": s, "noise": n, **pooled(mine)}
                    cal = [r for r in per_frame if r["densifier"] == v and r["intervals"] in ("frame", "sector")]
                    if cal:
                        p = pooled(cal)
                        row.update(calibration=unit, nll_cal=p["nll"], cov1_cal=p["cov1"], cov2_cal=p["cov2"])
                    rows.append(row)
                    curves.setdefault(v, []).extend(sc.z() for sc in scored.get(f"depth:{v}", []))
            log(f"{name}: {len(frames)} frames, {len(variants)} variants scored")
            done = datasets.index(name) + 1
            if done < len(datasets):  # what is finished is on disk: an interrupted ablation keeps it
                partial = f"# Kernel ablation: {done} of {len(datasets)} datasets done (partial)\n\n"
                write_results(out_dir, rows, partial + markdown_table(rows, COLUMNS) + "\n")
        plot = calibration_plot(
            out_dir / "figures" / "calibration.png", {v: coverage_curve(torch.cat(z)) for v, z in curves.items() if z}
        )
        md = "# Kernel ablation (beam hold-out; pooled over each dataset's frames)\n\n" + markdown_table(rows, COLUMNS)
        md += f"\n\nCalibration plot: {plot}. Runtime {log.elapsed:.0f} s.\n"
        write_results(out_dir, rows, md)
        print(md)
        return {"rows": rows, "runtime_s": log.elapsed, "out_dir": str(out_dir)}
