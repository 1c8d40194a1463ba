"""The densifier contract: a densifier's output is checked where it is produced (the evaluation's
call, the hold-out's), so a new densifier's mistake is one clear error naming it."""

import pytest
import torch
from torch import nn

from fusionnet.densify import NearestDensifier
from fusionnet.densify.cache import run_densifier
from fusionnet.densify.contract import Densified, checked_output, densified
from fusionnet.geometry import estimate_rings
from tests.conftest import KITTI_ROOT, need


class Returns(nn.Module):
    """A densifier that returns whatever ``make(sparse)`` gives."""

    def __init__(self, make):
        super().__init__()
        self.make = make

    def forward(self, grey, sparse):
        return self.make(sparse)


BAD = {
    "a dict": (lambda s: {"depth": s}, "must return \\(depth, variance"),
    "one tensor": (lambda s: s, "must return \\(depth, variance"),
    "wrong shape": (lambda s: (s[..., :-1], None), "returned depth \\(1, 1, 8, 11\\)"),
    "variance of the wrong shape": (lambda s: (s, s[..., :-1]), "variance \\(1, 1, 8, 11\\)"),
    "a list as variance": (lambda s: (s, [1.0]), "variance of type list"),
    "NaN depths": (lambda s: (torch.full_like(s, float("nan")), None), "96 non-finite depths of 96"),
}


@pytest.mark.parametrize("case", list(BAD), ids=str)
def test_bad_outputs_are_one_error_naming_the_densifier(case):
    make, msg = BAD[case]
    grey, sparse = torch.rand(8, 12), torch.zeros(8, 12)
    sparse[::2, ::3] = 4.0
    mod = Returns(make)
    with pytest.raises(ValueError, match=f"densifier Returns.*{msg}|{msg}"):
        run_densifier(mod, grey, sparse)
    with pytest.raises(ValueError, match=msg):
        densified(mod, grey[None, None], sparse[None, None])


def test_good_outputs_pass_unchanged():
    grey, sparse = torch.rand(1, 1, 8, 12), torch.zeros(1, 1, 8, 12)
    sparse[..., ::2, ::3] = 4.0
    d, v = NearestDensifier()(grey, sparse)
    out = checked_output(NearestDensifier(), (d, v), sparse)
    assert out[0] is d and out[1] is v
    got = densified(NearestDensifier(), grey, sparse)
    assert isinstance(got, Densified) and torch.equal(got.depth, d) and got.noise_var == 0.0 and got.ms == 0.0
    one = run_densifier(NearestDensifier(), grey[0, 0], sparse[0, 0])
    assert isinstance(one, Densified) and torch.equal(one.depth, d[0, 0]) and one.ms > 0


class BadDetail(nn.Module):
    """A ``Detailed`` densifier (``densify()``, like the GP) whose depths are NaN."""

    def densify(self, grey, sparse):
        return Densified(torch.full_like(sparse, float("nan")), None, 0.0)

    def forward(self, grey, sparse):
        return torch.full_like(sparse, float("nan")), None


def test_a_detailed_densifier_is_checked_too():
    grey, sparse = torch.rand(1, 1, 8, 12), torch.zeros(1, 1, 8, 12)
    with pytest.raises(ValueError, match="densifier BadDetail.*non-finite depths"):
        densified(BadDetail(), grey, sparse)


def test_the_holdout_reports_a_bad_densifier_in_its_row_and_scores_the_others():
    from fusionnet.data.holdout import KeepEvery
    from fusionnet.data.readers.kitti import read_kitti_object_frame
    from fusionnet.eval.holdout.task import evaluate_holdout

    f = read_kitti_object_frame(need(KITTI_ROOT), "000001")
    f.ring = estimate_rings(f.points, 64, "scan")
    bad = Returns(lambda s: (s[..., :-1], None))
    rows = evaluate_holdout([f], {"nearest": NearestDensifier(), "bad": bad}, KeepEvery(4), "kitti")
    by = {r["method"]: r for r in rows}
    assert "returned depth" in by["depth:bad"]["error"] and "densifier Returns" in by["depth:bad"]["error"]
    assert by["depth:nearest"]["rmse"] > 0 and "error" not in by["depth:nearest"]
