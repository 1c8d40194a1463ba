"""GP vs nearest on real KITTI frames: 16 of 64 beams in, scored at the held-out beams."""

import math

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from fusionnet.config import CONFIG_DIR
from fusionnet.data.kitti import read_kitti_object_frame
from fusionnet.eval.tasks.holdout import evaluate_holdout
from fusionnet.geometry import estimate_rings
from tests.conftest import KITTI_ROOT, need


def _densifier(name):
    with initialize_config_dir(str(CONFIG_DIR / "densifier"), version_base="1.3"):
        return instantiate(compose(name))


@pytest.fixture(scope="module")
def rows():
    root = need(KITTI_ROOT)
    frames = []
    for fr in ("000000", "000001", "000002"):
        f = read_kitti_object_frame(root, fr)
        f.ring = estimate_rings(f.points, 64, "scan")
        frames.append(f)
    dens = {"gp": _densifier("gp"), "nearest": _densifier("nearest")}
    return evaluate_holdout(frames, dens, keep_every=4, dataset="kitti")


def test_gp_beats_nearest_and_is_calibrated(rows):
    by = {(r["frame"], r["method"]): r for r in rows}
    for fr in ("kitti_000000", "kitti_000001", "kitti_000002"):
        gp, nn = by[(fr, "depth:gp")], by[(fr, "depth:nearest")]
        assert gp["n_points"] == nn["n_points"] > 10_000
        assert gp["rmse"] < nn["rmse"]
        assert 0.85 <= gp["cov2"] <= 0.99
        assert math.isnan(nn["cov2"])


def test_no_patch_fails_in_float32():
    root = need(KITTI_ROOT)
    gp = _densifier("gp")
    for fr in ("000000", "000001", "000002"):
        f = read_kitti_object_frame(root, fr)
        from fusionnet.geometry import project_to_depth_map

        full = project_to_depth_map(f.points, f.camera, f.extrinsics)  # all 64 beams: the densest case
        with torch.no_grad():
            out = gp.densify(f.grey[None, None], full[None, None])
        assert out.stats.failed == 0 and torch.isfinite(out.depth).all() and torch.isfinite(out.variance).all()
