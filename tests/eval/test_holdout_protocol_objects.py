"""The hold-out protocols as objects (:mod:`fusionnet.data.holdout`): each gives the splits of the
split functions it names, says whether its input is rings (only then may a frame's input-only
interval reference read them), and the GP fit accepts only those it can fit on."""

import pytest
import torch
from hydra import initialize_config_dir
from hydra.utils import instantiate

from fusionnet.cli.compose import compose_option
from fusionnet.config import CONFIG_DIR
from fusionnet.data.holdout import Blocks, KeepEvery, LeaveOneOut, block_holdout, holdout_protocol, ring_holdout
from fusionnet.data.readers.kitti import read_kitti_object_frame
from fusionnet.eval.holdout.fit import fit_rings
from fusionnet.eval.holdout.task import RunIntervals, evaluate_holdout
from fusionnet.geometry import estimate_rings
from tests.conftest import KITTI_ROOT, need


@pytest.fixture(scope="module")
def frame():
    f = read_kitti_object_frame(need(KITTI_ROOT), "000001")
    f.ring = estimate_rings(f.points, 64, "scan")
    return f


def test_each_protocol_splits_as_its_function(frame):
    (a,) = KeepEvery(4, 1).splits(frame)
    assert torch.equal(a.target, ring_holdout(frame, 4, 1).target)
    (b,) = Blocks(16, 4, 2).splits(frame)
    assert torch.equal(b.sparse, block_holdout(frame, 16, 4, 2).sparse)
    loo = LeaveOneOut((5, 9)).splits(frame)
    assert len(loo) == 2 and 5 not in loo[0].kept_rings and 9 not in loo[1].kept_rings and 9 in loo[0].kept_rings
    assert (KeepEvery(4).input_rings, LeaveOneOut().input_rings, Blocks().input_rings) == ((4, 0), None, None)


def test_the_input_reference_reads_rings_only_where_the_input_is_rings(frame):
    """Under image blocks the input is not the rings ``ring % keep_every == offset``: a reference
    computed from those rings would read returns the blocks score (the old code computed it)."""
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        gp = instantiate(compose_option("densifier", "gp"))
    for protocol, has_reference in ((KeepEvery(4), True), (Blocks(32, 4, 0), False)):
        scored: dict = {}
        evaluate_holdout([frame], {"gp": gp}, protocol, "kitti", RunIntervals("sector", reference=True), scored)
        (entry,) = scored["depth:gp"]
        assert (entry.reference is not None) == has_reference, protocol


def test_the_fit_reads_the_rings_it_may_read():
    assert fit_rings(KeepEvery(4)) == 4 and fit_rings(LeaveOneOut()) == 2
    with pytest.raises(ValueError, match="ring_offset must be 0"):
        fit_rings(KeepEvery(4, 1))
    with pytest.raises(ValueError, match="elevation_bands"):
        fit_rings(Blocks())


@pytest.mark.parametrize(
    "kwargs, msg",
    [
        ({"protocol": "sideways"}, "unknown hold-out protocol 'sideways'"),
        ({"keep_every": 1}, "data.keep_every must be an integer >= 2"),
        ({"keep_every": True}, "data.keep_every must be an integer"),
        ({"ring_offset": 4}, "must lie in \\[0, keep_every = 4\\)"),
        ({"holdout": "blocks", "block": 1}, "data.block must be an integer >= 2"),
        ({"protocol": "leave_one_out", "loo_rings": "1,3"}, "list of ring indices"),
        ({"protocol": "leave_one_out", "ring_offset": 2}, "applies to the keep-every protocol"),
        ({"loo_rings": [1]}, "applies to the leave_one_out protocol"),
    ],
)
def test_bad_protocol_settings_are_one_line_errors(kwargs, msg):
    with pytest.raises(ValueError, match=msg):
        holdout_protocol(**kwargs)


def test_protocols_are_frozen_and_compare_by_value():
    assert holdout_protocol("every", "blocks", 4, 1, None, 16) == Blocks(16, 4, 1)
    assert hash(LeaveOneOut([1, 3])) == hash(LeaveOneOut((1, 3)))  # type: ignore[arg-type]
    with pytest.raises(AttributeError):
        KeepEvery().keep_every = 3  # type: ignore[misc]
