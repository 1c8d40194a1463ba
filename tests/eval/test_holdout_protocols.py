"""Hold-out for any LiDAR (``data.holdout``): rings where the points form rings, elevation bands
where they do not (a solid-state or merged LiDAR), image blocks; each checked against the split
functions themselves, and a ring-less recording scored through the documented command path."""

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from fusionnet.config import CONFIG_DIR
from fusionnet.data.frame import Frame
from fusionnet.data.holdout import block_holdout, elevation_bands
from fusionnet.data.sequence import SequenceWriter
from fusionnet.eval.tasks.common import Log
from fusionnet.geometry.extrinsics import Extrinsics
from fusionnet.geometry.pinhole import PinholeCamera


def _run_task(cfg, out, log):
    """The task the data config builds (``configs/task/holdout.yaml``), run on its config."""
    from fusionnet.cli.evaluate import build_task, parts_from_config

    return build_task(cfg).run(parts_from_config(cfg), out, log)


def ringless_sequence(root, frames=2, n=6000, seed=0):
    """A pinhole camera looking along +x and a LiDAR whose returns have uniformly random elevations
    (no rings): a wall 8 m ahead and the floor 1.5 m below."""
    rng = np.random.default_rng(seed)
    cam = PinholeCamera(torch.tensor([[60.0, 0, 48], [0, 60.0, 32], [0, 0, 1]], dtype=torch.float64), 96, 64)
    lidar_to_cam = torch.tensor([[0, -1, 0, 0], [0, 0, -1, 0], [1, 0, 0, 0], [0, 0, 0, 1]], dtype=torch.float64)
    w = SequenceWriter(root, cam, Extrinsics(lidar_to_cam), {"rig": {"h_l": 1.5}})
    for _ in range(frames):
        az = rng.uniform(-0.7, 0.7, n)
        el = rng.uniform(-0.45, 0.3, n)
        d = np.where(el < -0.18, 1.5 / np.sin(-np.minimum(el, -0.18)), 8.0 / np.cos(el) / np.cos(az))
        xyz = np.stack([d * np.cos(el) * np.cos(az), d * np.cos(el) * np.sin(az), d * np.sin(el)], 1)
        img = rng.integers(0, 255, (64, 96, 3), dtype=np.uint8)
        w.add(img, {"xyz": xyz.astype(np.float32)}, np.eye(4))
    w.close()
    return root


def _cfg(path, *extra):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        return compose("eval", overrides=["data=sequence", f"data.path={path}", "densifiers=[nearest,dct]",
                                          "data.sensor_gp=null", "eval.figures=false", *extra])  # fmt: skip


def test_elevation_bands_are_equal_count_quantiles():
    pts = torch.randn(10_000, 3)
    band = elevation_bands(pts, 8)
    counts = torch.bincount(band, minlength=8)
    assert counts.sum() == 10_000 and (counts - 1250).abs().max() <= 1
    elev = torch.atan2(pts[:, 2], torch.hypot(pts[:, 0], pts[:, 1]))
    for b in range(7):  # bands are ordered by elevation, lowest first
        assert elev[band == b].max() <= elev[band == b + 1].min()
    with pytest.raises(ValueError, match="data.bands must be an integer >= 2"):
        elevation_bands(pts, 1)


def test_block_holdout_splits_the_projection():
    cam = PinholeCamera(torch.tensor([[60.0, 0, 48], [0, 60.0, 32], [0, 0, 1]], dtype=torch.float64), 96, 64)
    pts = torch.rand(5000, 3) * torch.tensor([2.0, 2.0, 1.0]) - torch.tensor([1.0, 1.0, -3.0])  # in front
    f = Frame(pts, np.zeros((64, 96, 3), np.uint8), cam, Extrinsics(torch.eye(4, dtype=torch.float64)))
    s = block_holdout(f, 16, 4, 1)
    full = f.sparse
    assert torch.equal(s.sparse + s.target, full) and not ((s.sparse > 0) & (s.target > 0)).any()
    r, c = torch.nonzero(s.sparse > 0).T
    assert (((r // 16) + (c // 16)) % 4 == 1).all()


def test_a_ringless_lidar_is_scored_by_elevation_bands(tmp_path):
    seq = ringless_sequence(tmp_path / "dgp_like")
    logs: list[str] = []

    class Recorder(Log):
        def __call__(self, msg: str) -> None:
            logs.append(msg)

    res = _run_task(_cfg(seq), tmp_path / "auto", Recorder())
    assert any("hold-out by elevation_bands" in m for m in logs), logs
    rows = [r for r in res["rows"] if "error" not in r]
    assert {r["method"] for r in rows} >= {"depth:nearest", "depth:dct"} and all(r["n_points"] > 100 for r in rows)
    assert all(np.isfinite(r["rmse"]) for r in rows)
    assert "hold-out by elevation_bands" in (tmp_path / "auto" / "results.md").read_text()
    with pytest.raises(ValueError, match="rings"):  # asking for rings where there are none: the error says so
        _run_task(_cfg(seq, "data.holdout=rings", "data.rings.method=elevation"), tmp_path / "r", Log())
    blocks = _run_task(_cfg(seq, "data.holdout=blocks", "data.block=16"), tmp_path / "b", Log())
    assert all(r["n_points"] > 100 for r in blocks["rows"] if "error" not in r)
    with pytest.raises(ValueError, match="data.holdout must be one of"):
        _run_task(_cfg(seq, "data.holdout=beams"), tmp_path / "x", Log())
