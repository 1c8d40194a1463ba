"""The cache of slow densifiers' outputs: a hit equals a fresh computation and keeps its measured
time; any change of settings, code fingerprint or input misses; a damaged entry is recomputed."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fusionnet.data.frame import Frame
from fusionnet.densify.cache import DensifiedCache, densifier_fingerprint
from fusionnet.densify.cp_completion import CPDensifier
from fusionnet.densify.nearest import NearestDensifier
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
    k = cache.key_of("cp", cp, _frame().grey, _frame().sparse)
    assert cache.key_of("cp", CPDensifier(rank=5, iters=20), _frame().grey, _frame().sparse) != k  # settings
    assert cache.key_of("cp", cp, _frame(shift=0.5).grey, _frame(shift=0.5).sparse) != k  # input
    assert cache.key_of("nearest", cp, _frame().grey, _frame().sparse) != k  # name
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
    from fusionnet.densify import DCTDensifier, FillMean, GPDensifier

    def gp(s):
        return GPDensifier(mean=FillMean(DCTDensifier(s=s, factor=2)))

    assert densifier_fingerprint(gp(10.0)) == densifier_fingerprint(gp(10.0))
    assert densifier_fingerprint(gp(10.0)) != densifier_fingerprint(gp(30.0))


def test_cached_densifier_for_the_heads(tmp_path, monkeypatch):
    """The heads' inputs: a batch is cached frame by frame, a hit is bit-identical to the module's
    output and never calls the module, another setting misses, and the
    heads' densifier is wrapped by default without changing the detectors' key."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from fusionnet.cli.training import detector_key, head_densifier
    from fusionnet.config import CONFIG_DIR
    from fusionnet.densify import GaussianLikelihood, GPDensifier
    from fusionnet.densify.cache import CachedDensifier

    f0, f1 = _frame(), _frame(shift=0.5)
    grey = torch.stack((f0.grey, f1.grey))[:, None]
    sparse = torch.stack((f0.sparse, f1.sparse))[:, None]
    gp = GPDensifier()
    # frame by frame (a batch pads windows of both frames alike: the same up to rounding only), in
    # inference mode as the cache computes them (the GP's in-place no-grad kernel rounds differently)
    with torch.inference_mode():
        refs = [gp(grey[b : b + 1], sparse[b : b + 1]) for b in range(2)]
    ref_d, ref_v = torch.cat([r[0] for r in refs]), torch.cat([r[1] for r in refs])
    cached = CachedDensifier(gp, tmp_path, "gp")
    d, v = cached(grey, sparse)
    assert torch.equal(d, ref_d) and torch.equal(v, ref_v)
    assert len(list((tmp_path / "gp").glob("*.npz"))) == 2
    calls = []
    monkeypatch.setattr(gp, "forward", lambda *a: calls.append(1) or (None, None))
    d2, v2 = cached(grey, sparse)
    assert not calls and torch.equal(d2, ref_d) and torch.equal(v2, ref_v)
    monkeypatch.undo()
    with pytest.raises(ValueError, match="differ in shape"):  # the module's own checks, before any write
        cached(grey[:1], sparse[:1, :, :, :-1])
    with pytest.raises(ValueError, match="shape"):
        cached(grey[0], sparse[0])
    other = CachedDensifier(GPDensifier(likelihood=GaussianLikelihood(0.2)), tmp_path, "gp")
    other(grey[:1], sparse[:1])
    assert len(list((tmp_path / "gp").glob("*.npz"))) == 3
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=[f"model.cache_dir={tmp_path}"])
        off = compose("eval", overrides=["model.cache_densified=false", "model.cache_dir=/elsewhere"])
    assert isinstance(head_densifier(cfg), CachedDensifier) and isinstance(head_densifier(off), GPDensifier)
    assert detector_key(cfg) == detector_key(off)  # where inputs are kept is not what is trained
    assert OmegaConf.select(cfg, "model.cache_dir") == str(tmp_path)


def test_head_inputs_show_progress_and_use_the_cache(tmp_path, monkeypatch):
    """DensifiedFrames (the heads' training set) wraps its frames in progress (fusionnet.progress) and,
    given a CachedDensifier, densifies each frame once across datasets."""
    import fusionnet.data.datamodule as dm
    from fusionnet.densify.cache import CachedDensifier

    seen = []

    def recording_track(it, desc, **kw):
        seen.append(desc)
        return it

    monkeypatch.setattr(dm, "track", recording_track)
    frames = [_frame(), _frame(shift=0.5)]
    for f in frames:
        f.gt_range = torch.ones(32, 64)
        f.gt_free = torch.zeros(32, 64, dtype=torch.bool)
    near = NearestDensifier()
    cached = CachedDensifier(near, tmp_path, "nearest")
    ref = near(frames[0].grey[None, None], frames[0].sparse[None, None])[0][0, 0]
    a = dm.DensifiedFrames(frames, cached)
    assert len(list((tmp_path / "nearest").glob("*.npz"))) == 2
    monkeypatch.setattr(near, "forward", lambda *_: pytest.fail("a cached frame was densified again"))
    b = dm.DensifiedFrames(frames, cached)
    assert seen == ["densify head inputs"] * 2
    for x, y in zip(a.items, b.items, strict=True):
        assert torch.equal(x["depth"], y["depth"])
    assert torch.equal(a.items[0]["depth"][0], ref)
