"""Camera-only transfer test on KITTI road frames (``data=kitti_road``): the HOG + SVM detector and the
grey-only learned head, trained on the built-in scenarios, scored against the road masks (accuracy,
precision, TPR, F1 and KITTI's MaxF)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from fusionnet.data.frame import read_image_rgb, rgb_to_grey
from fusionnet.eval.scoring import BinnedCurve
from fusionnet.eval.tables import SCORE_COLUMNS, SCORE_HEADERS, markdown_table
from fusionnet.eval.tasks.common import Log, write_results
from fusionnet.metrics.masks import mask_metrics
from fusionnet.viz.figures import fig11

if TYPE_CHECKING:
    from fusionnet.eval.parts import EvalParts


def read_road_mask(path: str | Path) -> tuple[torch.Tensor, torch.Tensor]:
    """A KITTI road ground-truth PNG: magenta (255, 0, 255) road, red (255, 0, 0) not road, black
    outside the valid area. Returns ``(road, valid)`` (H, W) bool."""
    m = read_image_rgb(path).astype(np.int32)
    road = (m[..., 0] > 127) & (m[..., 2] > 127)
    valid = m.sum(-1) > 0
    if not valid.any():
        raise ValueError(f"{path}: no valid pixel (not a KITTI road mask?)")
    return torch.from_numpy(road), torch.from_numpy(valid)


def max_f(prob: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor, steps: int = 101) -> tuple[float, float]:
    """KITTI road MaxF: the best F1 over ``steps`` evenly spaced thresholds (``p >= t``) of a
    probability map within ``valid``, and that threshold (the lowest one on ties)."""
    curve = BinnedCurve(steps)
    curve.update(prob[valid], gt[valid])
    return curve.best_f1()


class RoadTransferEvaluation:
    """Scores the image-only detectors, trained on the scenarios' training rendering, on KITTI road."""

    def __init__(self, *, name: str, road_root: str, road_frames: Sequence, figures: bool):
        if not road_frames:
            raise ValueError("data.road_frames is empty: list {image, gt} pairs under data.road_root")
        for k, fr in enumerate(road_frames):
            if not isinstance(fr, Mapping) or not all(key in fr for key in ("image", "gt")):
                raise ValueError(f"data.road_frames[{k}] must be {{image: <png>, gt: <png>}}, got {fr!r}")
        self.name, self.root, self.figures = str(name), Path(str(road_root)), bool(figures)
        self.frames = [(str(fr["image"]), str(fr["gt"])) for fr in road_frames]

    def run(self, parts: EvalParts, out_dir: Path, log: Log) -> dict:
        det = parts.detectors(log, head_inputs=[["grey"]])
        rows = []
        for image, gt in self.frames:
            rgb = read_image_rgb(self.root / image)
            road, valid = read_road_mask(self.root / gt)
            if road.shape != rgb.shape[:2]:
                raise ValueError(f"{gt}: mask {tuple(road.shape)} does not match image {rgb.shape[:2]}")
            grey = rgb_to_grey(rgb)
            probs = {"image": det.svm.predict_proba(grey)}
            for name, h in det.heads.items():
                with torch.no_grad():
                    probs[name] = torch.sigmoid(h({"grey": grey[None, None]}))[0, 0]
            masks = {"ground truth": road & valid}
            for name, p in probs.items():
                mf, th = max_f(p, road, valid)
                row: dict = {"dataset": self.name, "frame": Path(image).stem, "method": name}
                row.update(mask_metrics(p > 0.5, road, valid))
                rows.append({**row, "max_f": mf, "max_f_threshold": th})
                masks[name] = p > 0.5
            if self.figures:
                fig11(out_dir / "figures" / f"road_{Path(image).stem}.png", rgb, masks)
        runtime = log.elapsed
        cols = ("frame", "method", *SCORE_COLUMNS[:4], "max_f")
        md = f"# fusionnet evaluation: {self.name} (camera only; detectors trained on the scenarios)\n\n"
        md += markdown_table(rows, cols, ("frame", "method", *SCORE_HEADERS[:4], "MaxF"))
        md += f"\n\nRuntime {runtime:.0f} s.\n"
        write_results(out_dir, rows, md)
        print(md)
        return {"rows": rows, "runtime_s": runtime, "out_dir": str(out_dir)}
