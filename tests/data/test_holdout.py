import torch

from fusionnet.data.holdout import ring_holdout, ring_leave_one_out
from fusionnet.data.vlp16_sample import read_vlp16_sample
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
