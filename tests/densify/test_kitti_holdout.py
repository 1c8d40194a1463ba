"""GP vs nearest on real KITTI frames: 16 of 64 beams in, scored at the held-out beams."""

import math

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from fusionnet.config import CONFIG_DIR
from fusionnet.data.holdout import KeepEvery
from fusionnet.data.readers.kitti import read_kitti_object_frame
from fusionnet.eval.holdout.task import RunIntervals, evaluate_holdout
from fusionnet.geometry import estimate_rings
from tests.conftest import KITTI_ROOT, need


def _run_task(cfg, out, log):
    """The task the data config builds (``configs/task/holdout.yaml``), run on its config."""
    from fusionnet.cli.evaluate import build_task, parts_from_config

    return build_task(cfg).run(parts_from_config(cfg), out, log)


def _densifier(name):
    with initialize_config_dir(str(CONFIG_DIR / "densifier"), version_base="1.3"):
        return instantiate(compose(name))


@pytest.fixture(scope="module")
def frames():
    root = need(KITTI_ROOT)
    out = []
    for fr in ("000000", "000001", "000002"):
        f = read_kitti_object_frame(root, fr)
        f.ring = estimate_rings(f.points, 64, "scan")
        out.append(f)
    return out


@pytest.fixture(scope="module")
def rows(frames):
    dens = {"gp": _densifier("gp"), "nearest": _densifier("nearest")}
    return evaluate_holdout(frames, dens, KeepEvery(4), "kitti", RunIntervals("frame"))


def test_gp_beats_nearest_and_is_calibrated(rows):
    by = {(r["frame"], r["method"]): r for r in rows}
    for fr in ("kitti_000000", "kitti_000001", "kitti_000002"):
        gp, nn = by[(fr, "depth:gp")], by[(fr, "depth:nearest")]
        assert gp["n_points"] == nn["n_points"] > 10_000
        assert gp["rmse"] < nn["rmse"]
        assert 0.85 <= gp["cov2"] <= 0.99
        assert math.isnan(nn["cov2"])


def test_cross_frame_intervals(rows):
    """Rows ``:xcal``: the GP's depth, Student-t intervals from the other two frames' errors; pooled
    over the frames their coverages are near nominal where the uncalibrated ones are not."""
    methods = [r["method"] for r in rows]
    assert "depth:nearest:xcal" not in methods  # no variance, no calibrated row
    assert methods.index("depth:gp:xcal") == methods.index("depth:gp") + 1
    xs = [r for r in rows if r["method"] == "depth:gp:xcal"]
    assert xs and all(r["densifier"] == "gp" and r["intervals"] == "frame" for r in xs)
    base = {r["frame"]: r for r in rows if r["method"] == "depth:gp"}
    assert len(xs) == 3
    for x in xs:
        b = base[x["frame"]]
        assert (x["rmse"], x["mae"], x["ause"], x["n_points"]) == (b["rmse"], b["mae"], b["ause"], b["n_points"])
        assert 0.2 < x["dof"] < 30 and x["interval_scale"] > 0
    from fusionnet.eval.holdout.intervals import pooled_rows

    pooled = {p["method"]: p for p in pooled_rows(rows)}
    x, b = pooled["depth:gp:xcal"], pooled["depth:gp"]
    assert x["frames"] == 3 and x["rmse"] == b["rmse"]
    assert abs(x["cov1"] - 0.683) < abs(b["cov1"] - 0.683) and abs(x["cov1"] - 0.683) < 0.05
    assert abs(x["cov2"] - 0.954) < 0.03 and x["nll"] < b["nll"]


def test_reference_scales_make_frames_alike(frames, rows):
    """With each frame's input-only reference scale dividing its errors, the frames' coverages
    lie closer together than without (pooled still near nominal)."""
    adaptive = evaluate_holdout(
        frames, {"gp": _densifier("gp")}, KeepEvery(4), intervals=RunIntervals("frame", reference=True)
    )
    plain = [r["cov1"] for r in rows if r["method"] == "depth:gp:xcal"]
    xs = [r for r in adaptive if r["method"] == "depth:gp:xcal"]
    assert all(r["interval_reference"] > 0 for r in xs)
    assert max(r["cov1"] for r in xs) - min(r["cov1"] for r in xs) < max(plain) - min(plain)
    n = sum(r["n_points"] for r in xs)
    assert abs(sum(r["cov1"] * r["n_points"] for r in xs) / n - 0.683) < 0.05


def test_reference_scale_reads_the_input_rings_only(frames):
    """Moving every held-out return leaves a frame's reference scale unchanged; moving an input
    ring's returns changes it."""
    import copy

    from fusionnet.eval.holdout.inner import input_reference_scale

    gp, f = _densifier("gp"), frames[1]
    base = input_reference_scale(gp, f, 4)
    g = copy.copy(f)
    held = f.ring % 4 != 0
    g.points = torch.where(held[:, None], f.points * 0.5, f.points)
    assert input_reference_scale(gp, g, 4) == base
    g.points = torch.where((f.ring % 8 == 4)[:, None], f.points * 0.7, f.points)  # the inner split's targets
    assert input_reference_scale(gp, g, 4) != base
    # another phase of the kept rings (data.ring_offset=1): only rings 1 mod 4 are read
    base1 = input_reference_scale(gp, f, 4, offset=1)
    assert base1 != base
    g.points = torch.where((f.ring % 4 != 1)[:, None], f.points * 0.5, f.points)
    assert input_reference_scale(gp, g, 4, offset=1) == base1
    with pytest.raises(ValueError, match="offset"):
        input_reference_scale(gp, f, 4, offset=4)


def test_sector_intervals_leave_out_column_blocks():
    """Rows ``:scal`` on one frame: each eighth of the columns calibrated on the other seven."""
    root = need(KITTI_ROOT)
    f = read_kitti_object_frame(root, "000001")
    f.ring = estimate_rings(f.points, 64, "scan")
    rows = evaluate_holdout([f], {"gp": _densifier("gp")}, KeepEvery(4), intervals=RunIntervals("sector"))
    assert [r["method"] for r in rows] == ["depth:gp", "depth:gp:scal"]
    assert abs(rows[1]["cov1"] - 0.683) < abs(rows[0]["cov1"] - 0.683)
    with pytest.raises(ValueError, match="interval_calibration"):
        RunIntervals("frames")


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


def test_intervals_file_from_two_frames_is_the_third_frames_cross_frame_row(tmp_path):
    """A run on frames 000000 / 000001 writes intervals.json; scoring 000002 with it (rows ``:tcal``)
    gives what the three-frame run's leave-one-frame-out row for 000002 gives."""
    need(KITTI_ROOT)
    from fusionnet.eval.tasks.common import Log

    def run(frames, out, *extra):
        with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
            cfg = compose(
                "eval",
                overrides=[
                    "data=kitti_object",
                    f"data.frames={frames}",
                    "densifier=gp",
                    "densifier_name=gp",
                    "eval.figures=false",
                    *extra,
                ],
            )
        return {(r["frame"], r["method"]): r for r in _run_task(cfg, out, Log())["rows"]}

    three = run("[000000,000001,000002]", tmp_path / "three")
    run("[000000,000001]", tmp_path / "two")
    file = tmp_path / "two" / "intervals.json"
    one = run("[000002]", tmp_path / "one", f"eval.intervals_file={file}", "eval.interval_calibration=none")
    t, x = one[("kitti_000002", "depth:gp:tcal")], three[("kitti_000002", "depth:gp:xcal")]
    for k in ("cov1", "cov2", "nll", "dof", "interval_scale"):
        assert t[k] == pytest.approx(x[k], rel=1e-9), k
    assert "Rows `:tcal`" in (tmp_path / "one" / "results.md").read_text()

    # the same intervals as maps through the public API: the fraction of 000002's held-out returns
    # inside them is the row's coverage
    from fusionnet.data.holdout import ring_holdout
    from fusionnet.eval.holdout.inner import input_reference_scale, predictive_interval
    from fusionnet.metrics.intervals import LEVEL1, LEVEL2, load_intervals

    fit = load_intervals(file)["gp"]
    assert fit.reference == "inner_q68" and fit.range_power == 1.0
    f = read_kitti_object_frame(KITTI_ROOT, "000002")
    f.ring = estimate_rings(f.points, 64, "scan")
    gp, split = _densifier("gp"), ring_holdout(f, 4)
    ref = input_reference_scale(gp, f, 4, range_power=1.0)
    for level, key in ((LEVEL1, "cov1"), (LEVEL2, "cov2")):
        _, lo, hi = predictive_interval(gp, f.grey[None, None], split.sparse[None, None], fit, level, ref)
        m = split.target > 0
        inside = ((split.target >= lo[0, 0]) & (split.target <= hi[0, 0]))[m].double().mean()
        assert float(inside) == pytest.approx(t[key], abs=2e-3)
    with pytest.raises(ValueError, match="reference"):
        predictive_interval(gp, f.grey[None, None], split.sparse[None, None], fit, LEVEL1)
