"""The online methods read one mapping, ``ogm.online``: every method YAML passes it whole, an unknown
or moved key is one line naming it, and the settings (the cache and fit key) are those of the keys."""

from dataclasses import fields

import pytest
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from fusionnet.config import CONFIG_DIR, online_defaults
from fusionnet.eval.online_methods import OnlineMethod, SelfSupervisedImage
from fusionnet.fsd.online import OnlineSettings


def test_every_online_method_yaml_passes_ogm_online_whole():
    rows = ["lidar_memory", "image_selfsup", "image_selfsup_conv", "fusion_probabilistic"]
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=[f"method=[{','.join(rows)}]", "ogm.online.memory.window=2.0"])
    methods = {n: instantiate(node) for n, node in cfg.method.items()}
    assert {f.name for f in fields(OnlineSettings)} == set(online_defaults())  # the YAML's keys are the settings'
    for name, m in methods.items():
        assert m.online.memory.window == 2.0, name  # an override of ogm.online reaches every row
    assert methods["image_selfsup_conv"].image_model == "conv" and methods["image_selfsup"].image_model == "knn"
    assert methods["image_selfsup"].settings() == methods["fusion_probabilistic"].settings()  # one shared state


def test_unknown_and_moved_online_keys_are_one_line():
    with pytest.raises(ValueError, match=r"unknown online setting\(s\) \['windw'\]; known: \['resolution'"):
        OnlineMethod({"windw": 3})
    with pytest.raises(ValueError, match=r"\['memory', 'size'\] are read from `online` now \(ogm.online.<key>"):
        OnlineMethod(memory={"window": 2.0}, size=10.0)
    with pytest.raises(ValueError, match="unknown memory setting"):
        OnlineMethod({"memory": {"windw": 2.0}})
    with pytest.raises(ValueError, match="label_confirm"):
        OnlineMethod({"label_confirm": 1.5})


def test_missing_online_keys_take_the_same_defaults_as_the_yaml():
    bare, full = OnlineMethod().make_online(0.6), OnlineMethod(online_defaults()).make_online(0.6)
    assert bare.memory.settings == full.memory.settings
    assert bare.detector.settings == full.detector.settings and bare.settings == full.settings
    assert (bare.label_free, bare.label_occupied, bare.label_confirm) == (full.label_free, full.label_occupied,
                                                                          full.label_confirm)  # fmt: skip
    assert SelfSupervisedImage(image_model="conv").image_model == "conv"


def test_merged_overrides_update_only_the_fields_they_name():
    """``Pipeline(online={"selfsup": {"refine": True}})`` keeps the other selfsup fields (the
    ``fast`` preset over an edited bank must not fall back to the default bank); unknown and renamed
    keys are named, nested or not."""
    base = OnlineSettings.of({"selfsup": {"bank": 512, "k": 5}, "memory": {"window": 2.0}})
    m = base.merged({"selfsup": {"refine": True}, "label_confirm": 0.8})
    assert (m.selfsup.bank, m.selfsup.k, m.selfsup.refine, m.memory.window, m.label_confirm) == (512, 5, True, 2.0, 0.8)
    assert base.selfsup.refine is False  # frozen: a new object
    for bad, msg in (({"windw": 1}, r"unknown online setting\(s\) \['windw'\]"),
                     ({"memory": {"tau": 1.0}}, "memory.tau is memory.decay now"),
                     ({"selfsup": {"kk": 1}}, r"unknown selfsup setting\(s\) \['kk'\]"),
                     ({"selfsup": {"k": 600}}, r"selfsup.k \(600\) must not exceed selfsup.bank \(512\)")):  # fmt: skip
        with pytest.raises(ValueError, match=msg):
            base.merged(bad)
