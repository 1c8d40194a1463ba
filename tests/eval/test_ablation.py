"""``experiment=kernel_ablation``: one row per (dataset, variant) with the documented keys, pooled
per point, and a calibration plot."""

import json
import math

import pytest
import torch
from hydra import compose, initialize_config_dir

from fusionnet.cli.evaluate import evaluate
from fusionnet.config import CONFIG_DIR
from fusionnet.eval.holdout.intervals import pooled
from fusionnet.eval.tasks.ablation import coverage_curve


def test_pooling_and_coverage_curve():
    rows = [
        {"n_points": 1, "mae": 1.0, "rmse": 1.0, "nll": 1.0, "cov1": 1.0, "cov2": 1.0, "ause": 0.5, "ms": 1.0},
        {"n_points": 3, "mae": 2.0, "rmse": 3.0, "nll": 2.0, "cov1": 0.0, "cov2": 1.0, "ause": 1.5, "ms": 3.0},
    ]
    p = pooled(rows)
    assert p["n_points"] == 4 and p["mae"] == pytest.approx(1.75) and p["cov1"] == pytest.approx(0.25)
    assert p["rmse"] == pytest.approx(math.sqrt((1 + 3 * 9) / 4)) and p["ause"] == pytest.approx(1.0)
    z = torch.randn(200_000, generator=torch.Generator().manual_seed(0))
    c = coverage_curve(z)  # a standard normal is calibrated: the curve is the diagonal
    from fusionnet.eval.tasks.ablation import LEVELS

    assert abs(c - LEVELS).max() < 0.01
    assert (coverage_curve(2 * z) < LEVELS + 1e-9).all()  # overconfident: below the diagonal


def test_kernel_ablation_rows(tmp_path):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(
            "eval",
            overrides=[
                "experiment=kernel_ablation",
                "data.scenarios=[4]",
                "data.train_scenarios=[4]",
                "data.frames=2",
                "data.width=128",
                "data.height=64",
                f"data.cache_dir={tmp_path / 'seq'}",
                f"model.cache_dir={tmp_path / 'dens'}",
                "ablation.datasets=[scenarios]",
                "ablation.scenario_frames=1",
                "ablation.kernels=[spatial_grey,matern52]",
                "ablation.means=[dct]",
            ],
        )
    res = evaluate(cfg, tmp_path / "run")
    rows = json.loads((tmp_path / "run" / "results.json").read_text())
    assert len(rows) == len(res["rows"]) == 2 * 1 * 2 * 2  # kernels x means x spaces x noise models
    for r in rows:
        assert {"dataset", "kernel", "mean", "space", "noise", "mae", "rmse", "nll", "cov1", "cov2"} <= set(r)
        assert r["dataset"] == "scenarios" and 0 < r["mae"] <= r["rmse"] and 0 <= r["cov1"] <= r["cov2"] <= 1
        # one frame: Student-t intervals from the other image sectors
        assert r["calibration"] == "sector" and 0 <= r["cov1_cal"] <= r["cov2_cal"] <= 1 and math.isfinite(r["nll_cal"])
    assert (tmp_path / "run" / "figures" / "calibration.png").is_file()
    assert "partial" not in (tmp_path / "run" / "results.md").read_text()


def test_kernel_ablation_keeps_finished_datasets_when_a_later_one_fails(tmp_path):
    """The task is built from its config, then run on parts whose second dataset fails to read."""
    import dataclasses

    from fusionnet.cli.evaluate import build_task, parts_from_config
    from fusionnet.eval.tasks.common import Log

    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=["experiment=kernel_ablation", "data.scenarios=[4]", "data.train_scenarios=[4]",
                                         "data.frames=2", "data.width=128", "data.height=64",
                                         f"data.cache_dir={tmp_path / 'seq'}",
                                         "ablation.datasets=[scenarios,vlp16_sample]",
                                         "ablation.scenario_frames=1", "ablation.kernels=[spatial_grey]",
                                         "ablation.means=[dct]", "ablation.depth_spaces=[linear]"])  # fmt: skip
    parts = parts_from_config(cfg)
    real = parts.dataset_frames
    assert real is not None

    def frames(name, per_scenario):
        if name == "vlp16_sample":
            raise RuntimeError("interrupted")
        return real(name, per_scenario)

    (tmp_path / "run" / "figures").mkdir(parents=True)
    with pytest.raises(RuntimeError, match="interrupted"):
        build_task(cfg).run(dataclasses.replace(parts, dataset_frames=frames), tmp_path / "run", Log())
    rows = json.loads((tmp_path / "run" / "results.json").read_text())
    assert {r["dataset"] for r in rows} == {"scenarios"} and len(rows) == 2  # spatial_grey/dct/linear x noise models
    assert "1 of 2 datasets done (partial)" in (tmp_path / "run" / "results.md").read_text()
