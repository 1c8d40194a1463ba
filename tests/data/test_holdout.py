import torch

from fusionnet.data.holdout import ring_holdout, ring_leave_one_out
from fusionnet.data.readers.vlp16_sample import read_vlp16_sample
from fusionnet.geometry import project_to_depth_map
from tests.conftest import VLP16_ROOT, need


def test_held_out_returns_never_reach_the_input():
    f = read_vlp16_sample(need(VLP16_ROOT))
    split = ring_holdout(f, keep_every=4, offset=1)
    keep = f.ring % 4 == 1
    assert split.kept_rings == [1, 5, 9, 13]
    # the input is exactly the projection of the kept rings ...
    assert torch.equal(split.sparse, project_to_depth_map(f.points[keep], f.camera, f.extrinsics))
    # ... so no held-out return is in it, and scored pixels are disjoint from input pixels
    assert not ((split.sparse > 0) & (split.target > 0)).any()
    held_only = project_to_depth_map(f.points[~keep], f.camera, f.extrinsics)
    assert (split.target > 0).sum() > 0 and torch.equal(split.target[split.target > 0], held_only[split.target > 0])
    splits = list(ring_leave_one_out(f))
    assert len(splits) == 16
    for r, sp in enumerate(splits):
        assert r not in sp.kept_rings
        assert torch.equal(sp.sparse, project_to_depth_map(f.points[f.ring != r], f.camera, f.extrinsics))
        assert not ((sp.sparse > 0) & (sp.target > 0)).any()


def test_leave_one_out_on_chosen_rings():
    """``rings`` holds out only those (the same splits as the full protocol's), and bad lists raise."""
    import pytest

    f = read_vlp16_sample(need(VLP16_ROOT))
    full = list(ring_leave_one_out(f))
    odd = list(ring_leave_one_out(f, [1, 3, 5, 7, 9, 11, 13, 15]))
    assert len(odd) == 8
    for r, sp in zip(range(1, 16, 2), odd, strict=True):
        assert torch.equal(sp.target, full[r].target) and torch.equal(sp.sparse, full[r].sparse)
        assert sp.kept_rings == [x for x in range(16) if x != r]
    with pytest.raises(ValueError, match="not in the frame"):
        list(ring_leave_one_out(f, [3, 16]))
    with pytest.raises(ValueError, match="no ring"):
        list(ring_leave_one_out(f, []))
    with pytest.raises(ValueError, match="repeat"):
        list(ring_leave_one_out(f, [3, 5, 3]))
