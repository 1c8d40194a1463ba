import json
import math
from dataclasses import replace

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from fusionnet.data.datamodule import SequenceDataset
from fusionnet.data.frame import read_image_rgb
from fusionnet.data.sequence import Sequence
from fusionnet.data.sim.scenarios import get_scenario
from fusionnet.data.sim.scene import LABELS, Box, Material, Scene, Sphere, cast_rays
from fusionnet.data.sim.simulate import simulate_sequence
from fusionnet.data.sim.simulator import Rig, Simulator
from fusionnet.geometry import VLP16, EquirectangularCamera, project_points
from fusionnet.viz.figures import write_preview


def _sim(sid, w=512, h=256, **kw):
    return Simulator(get_scenario(sid), Rig(camera=EquirectangularCamera(w, h)), **kw)


def test_ray_casting_against_hand_computed_hits():
    scene = Scene(boxes=[Box((4.0, -1.0, 0.0), (5.0, 1.0, 2.0))], spheres=[Sphere((0.0, 3.0, 1.0), 0.5)])
    o = torch.tensor([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    d = torch.tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
    h = cast_rays(scene, o, d)
    assert h.t[0] == pytest.approx(4.0) and h.prim[0] == 1 and h.normal[0].tolist() == [-1.0, 0.0, 0.0]
    assert h.t[1] == pytest.approx(2.5) and h.prim[1] == 2
    assert torch.allclose(h.normal[1], torch.tensor([0.0, -1.0, 0.0]))
    assert h.t[2] == pytest.approx(1.0) and h.prim[2] == 0  # floor
    assert math.isinf(h.t[3]) and h.prim[3] == -1  # sky


def _consistency(sim, t):
    """Relative and absolute range errors of LiDAR returns against the camera's GT range."""
    sweep = sim.scan_lidar(t)
    tc = sim.paired_camera_time(t)
    cam = sim.render_camera(tc)
    # returns in the LiDAR frame at the camera time (ego-motion over the sweep removed), then
    # through the paper's extrinsics (dx, dy, H_C - H_L) into the camera
    pts = sim.sweep_to_camera_time(sweep, tc)
    pr = project_points(pts.double(), sim.rig.camera, sim.rig.extrinsics)
    ok = pr.valid
    # GT range sampled bilinearly at the return's sub-pixel position (pixel centres at +0.5): on a
    # floor seen at grazing angles the range changes by > 1 % within one pixel
    W, H = sim.rig.camera.width, sim.rig.camera.height
    uv = pr.uv[ok]
    grid = torch.stack((uv[:, 0] / W * 2 - 1, uv[:, 1] / H * 2 - 1), -1).float()[None, None]
    gt = F.grid_sample(cam.range[None, None].float(), grid, align_corners=False)[0, 0, 0].double()
    lab = cam.label[pr.row[ok], pr.col[ok]]
    out = {}
    for name in ("floor", "obstacle"):
        m = (gt > 0) & (lab == LABELS[name])
        err = pr.depth[ok][m] - gt[m]
        out[name] = (int(m.sum()), float((err.abs() / gt[m]).median()), float(err.abs().median()))
    return out


@pytest.mark.parametrize("sid", [1, 5])
def test_lidar_returns_match_camera_ground_truth(sid):
    # geometry: a noise-free LiDAR agrees with the camera's ground truth to < 1 % (median)
    rig = Rig(lidar=replace(VLP16, range_noise=0.0), camera=EquirectangularCamera(1024, 512))
    sim = Simulator(get_scenario(sid), rig, dropout=0.0)
    for t in (2.0, 6.0):
        for name, (n, rel, _) in _consistency(sim, t).items():
            assert n > 500, name
            assert rel < 0.01, f"{name}: median relative error {rel:.4f}"
    # with the VLP-16's 3 cm range noise the median absolute error is that noise's (0.674 sigma ~ 2 cm)
    noisy = _sim(sid, 1024, 512, dropout=0.0)
    _, _, abs_err = _consistency(noisy, 2.0)["obstacle"]
    assert 0.01 < abs_err < 0.035


def test_ball_in_blind_spot_seen_by_camera_not_by_lidar():
    sim = _sim(6, 256, 128)
    ball = LABELS["ball"]
    cam_hits = [int((sim.render_camera(t).label == ball).sum()) for t in (4.9, 5.0, 5.1)]
    assert all(n > 0 for n in cam_hits)
    for t in (4.8, 5.0, 5.2):
        assert int((sim.scan_lidar(t).label == ball).sum()) == 0
    # no floor return nearer than H_L / tan(15 deg) (minus vibration and range noise)
    sweep = sim.scan_lidar(3.0)
    floor = sweep.label == LABELS["floor"]
    horiz = sweep.d[floor] * torch.cos(sweep.beta[floor])
    assert horiz.min() > sim.rig.lidar.blind_spot_range() - 0.15


def test_hand_hit_by_lidar_and_not_free():
    sim = _sim(5, 256, 128)
    hits = sum(int((sim.scan_lidar(t).label == LABELS["hand"]).sum()) for t in np.arange(4.0, 6.4, 0.2))
    assert hits > 0
    cam = sim.render_camera(5.0)
    hand = cam.label == LABELS["hand"]
    assert hand.any() and not cam.free[hand].any()


def test_determinism_and_seed_dependence():
    a, b, c = _sim(2, 128, 64, seed=3), _sim(2, 128, 64, seed=3), _sim(2, 128, 64, seed=4)
    fa, fb, fc = a.render_camera(1.0), b.render_camera(1.0), c.render_camera(1.0)
    assert np.array_equal(fa.rgb, fb.rgb) and torch.equal(fa.range, fb.range)
    assert not np.array_equal(fa.rgb, fc.rgb)
    sa, sb = a.scan_lidar(1.0), b.scan_lidar(1.0)
    assert torch.equal(sa.d, sb.d) and torch.equal(sa.ring, sb.ring)


def test_lost_beam_and_dropout():
    sim = _sim(4, 64, 32, lost_beam=3, dropout=0.2)
    sw = sim.scan_lidar(1.0)
    assert not (sw.ring == 3).any()
    full = _sim(4, 64, 32, dropout=0.0).scan_lidar(1.0)
    assert 0.70 < sw.d.numel() / full.d.numel() < 0.80  # 15/16 rings x 80 %
    with pytest.raises(ValueError, match="lost_beam"):
        _sim(4, 64, 32, lost_beam=16)


def test_sequence_round_trip_and_dataset(tmp_path):
    out = simulate_sequence(6, tmp_path / "s6", frames=2, width=128, height=64)
    seq = Sequence(out)
    write_preview(out / "preview.png", seq.load(1))
    assert seq.load(1).h_l == pytest.approx(0.61) and seq.load(1).h_c == pytest.approx(0.55)  # the rig
    assert read_image_rgb(out / "preview.png").shape == (32, 3 * 64, 3)
    hazards = seq.manifest["hazards"]
    assert len(hazards) == 4 and {h["kind"] for h in hazards} >= {"ball", "dark"}
    assert 2 < len(seq) <= 2 + len(hazards) and seq.camera.width == 128  # 2 evenly spaced + hazard events
    objs = seq.manifest["objects"]
    assert objs[0]["kind"] == "floor" and any(o["label"] == "ball" and o["kind"] == "sphere" for o in objs)
    f = seq.load(1)
    sim = Simulator(get_scenario(6, seed=0), Rig(camera=EquirectangularCamera(128, 64)))
    sweep = sim.scan_lidar(f.lidar_time)
    cam = sim.render_camera(f.camera_time)
    assert torch.allclose(f.points, sweep.points(), atol=1e-5)
    assert np.array_equal(f.rgb, cam.rgb) and torch.equal(f.gt_free, cam.free)
    assert torch.equal(f.gt_range, cam.range.float()) and torch.equal(f.gt_instance, cam.instance.long())
    ds = SequenceDataset([out])
    item = ds[0]
    assert item["grey"].shape == (1, 64, 128) and item["sparse"].shape == (1, 64, 128)
    assert (item["sparse"] > 0).sum() > 100 and item["gt_free"].dtype == torch.float32


def test_bad_scenes_and_files(tmp_path):
    with pytest.raises(ValueError, match="lo < hi"):
        Scene(boxes=[Box((1, 0, 0), (0, 1, 1))]).validate()
    with pytest.raises(ValueError, match="unknown label"):
        Scene(boxes=[Box((0, 0, 0), (1, 1, 1), "tree")]).validate()
    with pytest.raises(ValueError, match="texture"):
        Material(0.5, "marble")
    with pytest.raises(ValueError, match="unknown scenario"):
        get_scenario(7)
    out = simulate_sequence(4, tmp_path / "s", frames=1, width=64, height=32)
    m = json.loads((out / "manifest.json").read_text())
    del m["extrinsics"]
    (out / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ValueError, match="extrinsics"):
        Sequence(out)
    out2 = simulate_sequence(4, tmp_path / "s2", frames=1, width=64, height=32)
    (out2 / "lidar" / "000000.npz").write_bytes(b"garbage")
    with pytest.raises(ValueError, match="corrupt"):
        Sequence(out2).load(0)
    with pytest.raises(FileNotFoundError, match="manifest"):
        Sequence(tmp_path)
