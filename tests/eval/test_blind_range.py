"""The blind-spot radius follows the LiDAR's height (a rig other than the paper's used to keep the
paper's 2.28 m: zones and the uncertainty fusion's trusted disc in the wrong place)."""

import math

import pytest

from fusionnet.eval.methods import UncertaintyFusion
from fusionnet.eval.online_methods import OnlineMethod
from fusionnet.geometry.lidar import VLP16, blind_spot_range


def test_blind_spot_range_is_the_lowest_beams_reach():
    # independent: the lowest VLP-16 beam (-15 degrees) meets the floor at h / tan(15 degrees)
    for h in (0.3, 0.61, 1.5):
        assert blind_spot_range(h) == pytest.approx(h / math.tan(math.radians(15)), rel=1e-12)
    assert blind_spot_range(0.61) == VLP16.blind_spot_range()
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="LiDAR height"):
            blind_spot_range(bad)


def test_online_methods_and_uncertainty_fusion_take_the_frames_height():
    m = OnlineMethod()
    assert m.make_online(1.22).blind_range == pytest.approx(blind_spot_range(1.22))
    assert m.make_online(0.61).blind_range == pytest.approx(2.2766, abs=1e-4)
    fixed = OnlineMethod(blind_range=3.0)
    assert fixed.make_online(1.22).blind_range == 3.0
    with pytest.raises(ValueError, match="blind_range"):
        OnlineMethod(blind_range=-1.0)
    with pytest.raises(ValueError, match="blind_range"):
        UncertaintyFusion(blind_range=-1.0)
    assert UncertaintyFusion().blind_range is None and UncertaintyFusion(blind_range=2.0).blind_range == 2.0


def test_one_setting_in_the_configs_reaches_every_method_that_takes_it():
    from hydra import compose, initialize_config_dir

    from fusionnet.cli.evaluate import build_methods
    from fusionnet.config import CONFIG_DIR

    names = ("lidar_memory", "image_selfsup", "fusion_probabilistic", "fusion_uncertainty", "fusion_uncertainty_head")
    for value, want in (("null", None), ("3.0", 3.0)):
        with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
            cfg = compose("eval", overrides=[f"ogm.blind_range={value}"])
        methods = build_methods(cfg)
        assert {n: methods[n].blind_range for n in names} == dict.fromkeys(names, want)
