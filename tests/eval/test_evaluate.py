"""``fusionnet-eval experiment=quick`` end to end: a well-formed results.json, results.md and figures."""

import json
import math

import pytest
import torch
from hydra import compose, initialize_config_dir

from fusionnet.cli.evaluate import evaluate
from fusionnet.config import CONFIG_DIR

METHODS = {
    "depth:gp",
    "depth:gp-uncertain",
    "depth:dct",
    "depth:cp",
    "depth:morphological",
    "depth:nearest",
    "image",
    "lidar",
    "fusion:conservative",
    "fusion:uncertainty",
    "fusion:conservative[head:grey]",
    "fusion:uncertainty[head:grey]",
}


@pytest.mark.slow
def test_quick_evaluation(tmp_path):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(
            "eval",
            overrides=[
                "experiment=quick",
                f"data.cache_dir={tmp_path / 'seq'}",
                f"model.cache_dir={tmp_path / 'dens'}",
                f"eval.detectors.cache_dir={tmp_path / 'det'}",
            ],
        )
    res = evaluate(cfg, tmp_path / "run")
    rows = json.loads((tmp_path / "run" / "results.json").read_text())
    assert rows == json.loads(json.dumps(res["rows"]))
    methods = {r["method"] for r in rows}
    assert METHODS <= methods and any(m.startswith("head:") for m in methods)
    assert {r["scenario"] for r in rows} == {f"scenario{i}" for i in range(1, 7)} | {"all"}
    assert {r["region"] for r in rows} == {"image", "blind_spot", "lidar_band", "beyond"}
    by = {(r["scenario"], r["method"], r["region"]): r for r in rows}
    for (sc, m, region), r in by.items():
        assert {"accuracy", "precision", "tpr", "f1", "iou", "n_pixels", "hazards", "hazard_recall"} <= set(r)
        assert 0.0 <= r["accuracy"] <= 1.0
        if region == "image":  # whole frames (3 evenly spaced + one per hazard event), regions partition them
            assert r["n_pixels"] % (256 * 128) == 0 and r["n_pixels"] >= 3 * 256 * 128
            assert sum(by[(sc, m, g)]["n_pixels"] for g in ("blind_spot", "lidar_band", "beyond")) == r["n_pixels"]
        if sc == "all":
            parts = [by[(f"scenario{i}", m, region)] for i in range(1, 7)]
            assert r["n_pixels"] == sum(p["n_pixels"] for p in parts)
            assert r["hazards"] == sum(p["hazards"] for p in parts)
    blind = by[("all", "lidar", "blind_spot")]
    assert blind["hazards"] >= 12 and blind["hazard_recall"] <= 0.2  # no return reaches them: the LiDAR misses them
    for r in rows:
        for k in ("precision", "tpr", "f1", "iou", "hazard_recall"):
            assert math.isnan(r[k]) or 0.0 <= r[k] <= 1.0
    md = (tmp_path / "run" / "results.md").read_text()
    assert md.startswith("# fusionnet evaluation") and "Table 1" in md and "0.933" in md
    figs = sorted(p.name for p in (tmp_path / "run" / "figures").glob("*.png"))
    assert len(figs) == 18
    assert "Hazard recall" in md and "LiDAR blind spot" in md
    logged = (tmp_path / "run" / "eval.log").read_text().splitlines()  # the progress lines, as printed
    assert logged[0].endswith(f"torch threads: {torch.get_num_threads()} (threads=auto)") and "wrote " in logged[-1]


def test_real_data_holdout_rows(tmp_path):
    from tests.conftest import KITTI_ROOT, need

    need(KITTI_ROOT)
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(
            "eval",
            overrides=["data=kitti_object", "densifier=nearest", "data.frames=[000001]"],
            return_hydra_config=True,
        )
    res = evaluate(cfg, tmp_path / "run")
    rows = json.loads((tmp_path / "run" / "results.json").read_text())
    assert len(rows) == 1 == len(res["rows"])
    r = rows[0]
    assert {"dataset", "frame", "method", "mae", "rmse", "nll", "cov1", "cov2", "ause", "ms", "n_points"} <= set(r)
    assert r["dataset"] == "kitti_object" and r["frame"] == "kitti_000001" and r["n_points"] > 10_000
    assert 0 < r["mae"] < r["rmse"] < 10


def test_data_without_task_or_with_a_bad_task(tmp_path):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=["~data.task"])
        bad = compose("eval", overrides=["~data.task", "+data.task={_target_:fusionnet.eval.tables.fmt,v:1}"])
        extra = compose("eval", overrides=["+data.task.colour=red"])
    with pytest.raises(ValueError, match="names no evaluation task"):
        evaluate(cfg, tmp_path / "run")
    with pytest.raises(ValueError, match="has no run"):
        evaluate(bad, tmp_path / "run")
    with pytest.raises(ValueError, match="ScenarioEvaluation.*colour"):  # a setting the task does not take
        evaluate(extra, tmp_path / "run")


def test_a_densifier_node_without_a_name_is_a_clear_error(tmp_path):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=["densifier=nearest", "data=kitti_object"])
    from fusionnet.cli.evaluate import densifier_configs

    with pytest.raises(ValueError, match="densifier_name"):
        densifier_configs(cfg)
    cfg.densifier_name = "mine"
    assert list(densifier_configs(cfg)) == ["mine"]


def test_imported_sequence_holdout_and_figure(tmp_path):
    from fusionnet.data.readers.importers import import_recording
    from tests.conftest import VLP16_ROOT, need

    import_recording("vlp16_sample", need(VLP16_ROOT), tmp_path / "seq")
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(
            "eval",
            overrides=["data=sequence", f"data.path={tmp_path / 'seq'}", "densifier=nearest"],
            return_hydra_config=True,
        )
    res = evaluate(cfg, tmp_path / "run")
    (r,) = res["rows"]
    assert r["method"] == "depth:nearest" and r["n_points"] > 500 and r["rmse"] > 0
    assert (tmp_path / "run" / "figures" / "real_seq_000.png").is_file()


def test_road_mask_and_max_f(tmp_path):
    import cv2
    import numpy as np
    import torch

    from fusionnet.eval.tasks import max_f, read_road_mask

    m = np.zeros((4, 6, 3), np.uint8)
    m[:2] = (255, 0, 255)  # road (RGB magenta)
    m[2] = (255, 0, 0)  # not road
    cv2.imwrite(str(tmp_path / "gt.png"), m[..., ::-1])
    road, valid = read_road_mask(tmp_path / "gt.png")
    assert road.sum() == 12 and valid.sum() == 18
    prob = torch.zeros(4, 6)
    prob[:2] = 0.7
    prob[2, :3] = 0.6  # false positives below 0.65
    f, th = max_f(prob, road, valid)
    assert f == pytest.approx(1.0) and 0.6 < th <= 0.7
    (tmp_path / "black.png").write_bytes(cv2.imencode(".png", np.zeros((2, 2, 3), np.uint8))[1].tobytes())
    with pytest.raises(ValueError, match="no valid pixel"):
        read_road_mask(tmp_path / "black.png")


def _quick(tmp_path, *extra):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        return compose(
            "eval",
            overrides=[
                "experiment=quick",
                "data=scenario4",
                "data.train_scenarios=[4]",
                "eval.figures=false",
                f"data.cache_dir={tmp_path / 'seq'}",
                f"model.cache_dir={tmp_path / 'dens'}",
                f"eval.detectors.cache_dir={tmp_path / 'det'}",
                *extra,
            ],
            return_hydra_config=True,
        )


def test_single_densifier_run_feeds_the_heads_the_configured_depth(tmp_path):
    res = evaluate(_quick(tmp_path, "densifier=nearest", "model.densifier=nearest"), tmp_path / "run")
    methods = {r["method"] for r in res["rows"]}
    assert "depth:nearest" in methods and "depth:gp" not in methods and "head:grey+depth+logvar" in methods
    assert "depth:nearest-uncertain" not in methods  # no variance, no uncertainty-aware row


@pytest.mark.slow
def test_any_densifier_with_a_variance_gets_the_uncertain_row(tmp_path):
    """A regression: ``densifier=gp_scenarios`` lost its uncertainty-aware row (keyed on "gp")."""
    res = evaluate(_quick(tmp_path, "densifier=gp_scenarios", "method=[depth,depth_uncertain]"), tmp_path / "run")
    methods = [r["method"] for r in res["rows"] if r["scenario"] == "all" and r["region"] == "image"]
    assert methods == ["depth:gp_scenarios", "depth:gp_scenarios-uncertain"]


def test_a_failing_method_is_reported_and_the_others_are_written(tmp_path):
    cfg = _quick(tmp_path, "densifier=nearest", "model.enabled=false", "method=[depth,lidar]")
    from omegaconf import open_dict

    with open_dict(cfg):
        cfg.method["broken"] = {"_target_": "fusionnet.eval.methods.FreeSpaceMethod"}  # masks() raises
    res = evaluate(cfg, tmp_path / "run")
    assert "broken" in res["failures"] and "NotImplementedError" in res["failures"]["broken"]
    assert {r["method"] for r in res["rows"]} == {"depth:nearest", "lidar"}
    assert "Failed methods" in (tmp_path / "run" / "results.md").read_text()


def test_a_failing_densifier_on_real_data_keeps_the_other_rows(tmp_path):
    from tests.conftest import KITTI_ROOT, need

    need(KITTI_ROOT)
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(
            "eval",
            overrides=[
                "data=kitti_object",
                "data.frames=[000001]",
                "densifiers=[nearest,morphological]",
                "eval.figures=false",
            ],  # fmt: skip
        )
    from hydra.utils import instantiate

    from fusionnet.densify import MorphologicalDensifier, NearestDensifier
    from fusionnet.eval.holdout.task import evaluate_holdout

    frames = instantiate(cfg.data.source).frames()
    rows = evaluate_holdout(frames, {"nearest": NearestDensifier(), "ipb": MorphologicalDensifier(max_depth=10.0)})
    by = {r["method"]: r for r in rows}
    assert by["depth:nearest"]["rmse"] > 0 and "max_depth" in by["depth:ipb"]["error"]
    auto = evaluate_holdout(frames, {"ipb": MorphologicalDensifier()})  # sized to the sensor: works
    assert auto[0]["rmse"] > 0 and "error" not in auto[0]


def test_image_source_typos_are_errors_not_missing_rows():
    from types import SimpleNamespace

    from fusionnet.eval.methods import UncertaintyFusion

    with pytest.raises(ValueError, match="image_source"):
        UncertaintyFusion(image_source="hed:grey")
    m = UncertaintyFusion(image_source="head:gray")
    assert m.suffix == "[head:gray]"
    no_heads = SimpleNamespace(detectors=SimpleNamespace(heads={}))
    assert m.has_image_source(no_heads) is False  # model.enabled=false: the row is simply absent
    with pytest.raises(ValueError, match="not a trained head"):
        m.has_image_source(SimpleNamespace(detectors=SimpleNamespace(heads={"head:grey": None})))
