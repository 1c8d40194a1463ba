"""fusionnet.rig: your sensor from a calib.json, the LiDAR height fitted to the floor, levelling."""

import json
import math

import numpy as np
import pytest
import torch
from sklearn.linear_model import RANSACRegressor

from fusionnet.config import shared_data_dir
from fusionnet.data.readers.labels import read_region_labels
from fusionnet.data.readers.pcd import read_pcd
from fusionnet.rig import Rig, estimate_lidar_height

VLP = shared_data_dir() / "vlp16_camera_1frame"


def tilted_floor(h: float, pitch_deg: float, n: int = 4000, seed: int = 0) -> np.ndarray:
    """A floor ``h`` below a LiDAR pitched by ``pitch_deg``, with 1 cm noise and a few boxes."""
    g = np.random.default_rng(seed)
    xy = g.uniform(-12, 12, (n, 2))
    floor = np.column_stack((xy, np.full(n, -h) + g.normal(0, 0.01, n)))
    boxes = np.column_stack((g.uniform(3, 6, (300, 2)), g.uniform(-h + 0.1, -h + 0.6, 300)))
    pts = np.concatenate((floor, boxes))
    a = math.radians(pitch_deg)
    rot = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    return pts @ rot.T  # the sensor's frame: the floor tilted by pitch_deg


def test_height_and_tilt_of_a_tilted_floor():
    pts = tilted_floor(0.9, 2.0)
    fit = estimate_lidar_height(pts)
    assert abs(fit.h_l - 0.9) < 0.005 and abs(fit.tilt_deg - 2.0) < 0.1 and fit.residual < 0.02
    level = (pts @ fit.leveling().T)[:4000]  # the floor returns, levelled
    assert abs(float(np.median(level[:, 2])) + 0.9) < 0.005 and float(np.std(level[:, 2])) < 0.015


@pytest.mark.skipif(not VLP.is_dir(), reason="the VLP-16 sample is not in data/")
def test_vlp16_height_agrees_with_ransac():
    c = read_pcd(VLP / "1621940222454757.pcd")
    pts = np.stack([c["x"], c["y"], c["z"]], 1).astype(np.float64)
    fit = estimate_lidar_height(pts)
    r = np.hypot(pts[:, 0], pts[:, 1])
    low = pts[(r > 1) & (r < 15) & (pts[:, 2] < -0.05)]
    ransac = RANSACRegressor(residual_threshold=0.05, random_state=0).fit(low[:, :2], low[:, 2])
    a, (b, cc) = ransac.estimator_.intercept_, ransac.estimator_.coef_
    h_ref = -a / math.sqrt(1 + b * b + cc * cc)
    assert abs(fit.h_l - h_ref) < 0.03 and 0.8 < fit.h_l < 1.4


def test_from_calib_height_given_fitted_or_refused(tmp_path):
    calib = {"K": [[500, 0, 320], [0, 500, 240], [0, 0, 1]], "width": 640, "height": 480,
             "lidar_to_camera": [[0, -1, 0, 0], [0, 0, -1, 0.2], [1, 0, 0, 0], [0, 0, 0, 1]]}  # fmt: skip
    path = tmp_path / "calib.json"
    path.write_text(json.dumps(calib))
    with pytest.raises(ValueError, match=r"calib.json: no LiDAR height; give it \(h_l=<metres>"):
        Rig.from_calib(path)
    assert Rig.from_calib(path, h_l=0.7).h_l == 0.7 and Rig.from_calib(path, h_l=0.7).floor is None
    path.write_text(json.dumps({**calib, "h_l": 0.65}))
    assert Rig.from_calib(path).h_l == 0.65
    path.write_text(json.dumps({**calib, "h_l": "high"}))
    with pytest.raises(ValueError, match="'h_l' must be a height"):
        Rig.from_calib(path)
    path.write_text(json.dumps(calib))
    with pytest.raises(ValueError, match="no floor to fit"):
        Rig.from_calib(path, points=np.zeros((10, 3)))
    pts = tilted_floor(0.8, 3.0)
    rig = Rig.from_calib(path, points=pts)
    assert abs(rig.h_l - 0.8) < 0.005 and abs(rig.floor.tilt_deg - 3.0) < 0.1
    # the level frame sees the same image: the levelled points project where the raw ones did
    raw = rig.extrinsics.apply(torch.as_tensor(pts))
    lev = rig.level_extrinsics.apply(rig.levelled(pts).double())
    assert torch.allclose(raw.float(), lev.float(), atol=1e-4)
    pose = np.eye(4)
    pose[:3, 3] = (3.0, -1.0, 0.2)
    pose[:2, :2] = [[0.8, -0.6], [0.6, 0.8]]  # world from sensor: the same world points either way
    world_raw = pts @ pose[:3, :3].T + pose[:3, 3]
    lp = rig.levelled_pose(pose)
    world_lev = rig.levelled(pts).double().numpy() @ lp[:3, :3].T + lp[:3, 3]
    assert np.allclose(world_raw, world_lev, atol=1e-4)
    assert rig.pipeline().h_l == rig.h_l
    with pytest.raises(ValueError, match="h_l must be a positive"):
        Rig(rig.camera, rig.extrinsics, h_l=-1.0)


@pytest.mark.skipif(not VLP.is_dir(), reason="the VLP-16 sample is not in data/")
def test_the_hand_labels_load_and_score():
    labels = read_region_labels(VLP / "derived" / "free_space_labels.json")
    assert labels.free.shape == (720, 1280) and not (labels.free & labels.not_free).any()
    assert labels.score(labels.free) == {"accuracy": 1.0, "free_recall": 1.0, "obstacle_recall": 1.0,
                                         "free_pixels": int(labels.free.sum()),
                                         "obstacle_pixels": int(labels.not_free.sum())}  # fmt: skip
    assert labels.score(np.zeros((720, 1280), bool))["free_recall"] == 0.0
    with pytest.raises(ValueError, match="labels are"):
        labels.score(np.zeros((10, 10), bool))


def test_bad_label_files(tmp_path):
    p = tmp_path / "l.json"
    for doc, msg in (({"format": "x"}, "not a fusionnet-labels"),
                     ({"format": "fusionnet-labels", "width": 0, "height": 4}, "'width' must be"),
                     ({"format": "fusionnet-labels", "width": 4, "height": 4, "free": [[[0, 0], [9, 0], [0, 3]]]},
                      "leaves the 4 x 4 image"),
                     ({"format": "fusionnet-labels", "width": 4, "height": 4, "free": [[[0, 0], [1, 0]]]},
                      "at least 3"),
                     ({"format": "fusionnet-labels", "width": 4, "height": 4, "free": [[[0, 0], [4, 0], [0, 4]]],
                       "not_free": [[[0, 0], [4, 0], [0, 4]]]}, "overlap")):  # fmt: skip
        p.write_text(json.dumps(doc))
        with pytest.raises(ValueError, match=msg):
            read_region_labels(p)
