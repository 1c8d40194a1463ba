"""Frame sources built from the data configs' ``source`` nodes: the frames they list and load equal
the readers' own, and a bad source is one clear error when it is built (nothing read)."""

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from fusionnet.config import CONFIG_DIR
from fusionnet.data.readers.kitti import read_kitti_object_frame
from fusionnet.data.sources import RecordingSource, Rings, ScenarioSource, SequenceSource, holdout_frames
from tests.conftest import KITTI_ROOT, need


def _source(*overrides):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        return instantiate(compose("eval", overrides=list(overrides)).data.source)


def test_recording_source_reads_what_the_reader_reads():
    root = need(KITTI_ROOT)
    src = _source("data=kitti_object", "data.frames=[000001]")
    assert isinstance(src, RecordingSource) and (src.rings.method, src.rings.n) == ("scan", 64)
    ((name, load),) = src.items()
    ref = read_kitti_object_frame(root, "000001")
    got = load()
    assert torch.equal(got.points, ref.points) and got.name == ref.name
    frames, kind = holdout_frames(src, "auto")
    assert kind == "rings" and int(frames[0].ring.max()) == 63


def test_every_data_config_names_a_source():
    kinds = {"kitti_object": RecordingSource, "vlp16_sample": RecordingSource, "nuscenes": RecordingSource,
             "all": ScenarioSource, "scenario2": ScenarioSource}  # fmt: skip
    for data, cls in kinds.items():
        assert isinstance(_source(f"data={data}"), cls), data
    assert isinstance(_source("data=sequence", "data.path=/somewhere"), SequenceSource)


@pytest.mark.parametrize(
    "kwargs, msg",
    [
        ({"reader": {"root": "x"}, "frames": ["a"]}, "needs a _target_"),
        ({"reader": {"_target_": "fusionnet.no_such.reader"}, "frames": ["a"]}, "is not a function"),
        (
            {"reader": {"_target_": "fusionnet.data.readers.kitti.read_kitti_object_frame"}, "frames": []},
            "frames is empty",
        ),
        ({"reader": print, "frames": [1], "rings": {"method": "guess"}}, "data.rings.method"),
        ({"reader": print, "frames": [1], "rings": {"n": 0}}, "data.rings.n"),
        ({"reader": print, "frames": [1], "rings": {"beams": 4}}, "unknown keys"),
    ],
)
def test_bad_recording_sources(kwargs, msg):
    with pytest.raises(ValueError, match=msg):
        RecordingSource(**kwargs)


def test_sequence_source_needs_a_path_and_checks_holdout_kinds():
    with pytest.raises(ValueError, match="data.path is not set"):
        SequenceSource(path="???")
    src = SequenceSource(path="/nonexistent", rings=Rings("field"))
    with pytest.raises(ValueError, match="data.holdout must be one of"):
        holdout_frames(src, "stripes")
