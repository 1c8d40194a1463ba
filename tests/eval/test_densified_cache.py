"""The cache of slow densifiers' outputs: a hit equals a fresh computation and keeps its measured
time; any change of settings, code fingerprint or input misses; a damaged entry is recomputed."""

from __future__ import annotations

import numpy as np
import torch

from fusionnet.data.frame import Frame
from fusionnet.densify.cp_completion import CPDensifier
from fusionnet.densify.nearest import NearestDensifier
from fusionnet.eval.cache import DensifiedCache, densifier_fingerprint
from fusionnet.eval.context import densify
from fusionnet.geometry import EquirectangularCamera, Extrinsics


def _frame(shift=0.0):
    g = torch.Generator().manual_seed(0)
    pts = torch.rand(300, 3, generator=g) * torch.tensor([6.0, 8, 2]) + torch.tensor([1.0 + shift, -4, -1])
    rgb = (torch.rand(32, 64, 3, generator=g) * 255).to(torch.uint8).numpy()
    return Frame(pts, rgb, EquirectangularCamera(64, 32), Extrinsics.paper())


def test_hit_equals_fresh_and_keeps_the_measured_time(tmp_path):
    cache = DensifiedCache(tmp_path, ["cp"])
    cp = CPDensifier(rank=4, iters=20)
    first = densify(cp, _frame(), cache, "cp")
    assert len(list((tmp_path / "cp").glob("*.npz"))) == 1
    again = densify(cp, _frame(), cache, "cp")
    assert torch.equal(again.depth, first.depth) and again.variance is None and again.ms == first.ms
    fresh = densify(cp, _frame())  # no cache: computed again, same result (thread-independent)
    assert torch.equal(fresh.depth, first.depth)


def test_changes_miss_and_damage_is_recomputed(tmp_path):
    cache = DensifiedCache(tmp_path, ["cp", "nearest"])
    cp = CPDensifier(rank=4, iters=20)
    k = cache.key("cp", cp, _frame())
    assert cache.key("cp", CPDensifier(rank=5, iters=20), _frame()) != k  # settings
    assert cache.key("cp", cp, _frame(shift=0.5)) != k  # input
    assert cache.key("nearest", cp, _frame()) != k  # name
    assert densifier_fingerprint(NearestDensifier()) != densifier_fingerprint(cp)  # class and source
    densify(cp, _frame(), cache, "cp")
    path = cache.path("cp", k)
    path.write_bytes(b"PK\x03\x04 damaged")
    out = densify(cp, _frame(), cache, "cp")
    assert np.isfinite(out.depth.numpy()).all() and cache.get("cp", k) is not None  # rewritten
    assert densify(NearestDensifier(), _frame(), DensifiedCache(tmp_path, []), "nearest") is not None
    assert not (tmp_path / "nearest").exists()  # only the named densifiers are kept


def test_a_submodule_setting_changes_the_key():
    """A GP with a fill prior: the prior's plain attributes (DCT's s) are part of the fingerprint."""
    from fusionnet.densify import DCTDensifier, GPDensifier

    def gp(s):
        return GPDensifier(mean="fill", prior=DCTDensifier(s=s, factor=2))

    assert densifier_fingerprint(gp(10.0)) == densifier_fingerprint(gp(10.0))
    assert densifier_fingerprint(gp(10.0)) != densifier_fingerprint(gp(30.0))
