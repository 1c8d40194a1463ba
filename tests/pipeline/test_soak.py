"""The soak (fusionnet.eval.soak, scripts/soak_pipeline.py) in short: 200 frames of a faulty stream."""

from collections import Counter
from dataclasses import replace

import pytest

from fusionnet import Pipeline
from fusionnet.data.sequence import Sequence
from fusionnet.data.sim.simulate import simulate_sequence
from fusionnet.data.sweeps import render_history, sequence_stream
from fusionnet.eval.soak import FAULTS, faulty_stream, heap_mb, soak


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    out = []
    for s in (3, 6):
        root = simulate_sequence(s, tmp_path_factory.mktemp("s") / f"s{s}", frames=5, width=128, height=64)
        render_history(root)
        thin = [(replace(f, points=f.points[::4]), [replace(w, points=w.points[::4]) for w in h[-3:]])
                for _, f, h in sequence_stream(Sequence(root))]  # fmt: skip
        out.append(thin)  # every 4th return, 3 sweeps before each frame: the short version's cost
    return out


def test_the_stream_injects_every_fault_and_keeps_time_going(scenes):
    items = list(faulty_stream(scenes, 200, seed=0, p_fault=0.3))
    assert len(items) == 200
    assert set(Counter(i.fault for i in items)) == {"", *FAULTS}
    assert list(faulty_stream(scenes, 200, seed=0, p_fault=0.3))[57].fault == items[57].fault  # seeded


def test_200_frames_of_a_faulty_stream(scenes):
    f0 = scenes[0][0][0]
    made: list[Pipeline] = []

    def make():
        made.append(Pipeline(f0.camera, f0.extrinsics, h_l=f0.h_l, h_c=f0.h_c))
        return made[-1]

    rows = []
    result = soak(make, scenes, frames=200, seed=1, p_fault=0.2, block=50, report=rows.append)
    assert [r["frames"] for r in result["rows"]] == [50, 100, 150, 200] and rows == result["rows"]
    assert result["identical_before_first_fault"] >= 1
    passes = result["fault_free_passes"]  # after a scene's relocalisation the pipeline is a new one
    assert passes["frames"] >= 5 and passes["equal"] == passes["frames"], passes
    pipe = made[-1]
    window = pipe.online.memory.window
    times = [it[0] for it in pipe.online.memory._items]
    assert times == sorted(times) and times[-1] - times[0] <= window + 1e-9  # bounded by the window
    assert len(pipe.online.detector._x) <= pipe.online.detector.buffer_frames
    assert len(pipe.online.image_memory) <= len(times) + 1
    for r in result["rows"]:
        assert r["faults"] > 0 and r["resets"] > 0
        assert 0.8 < r["soak"]["accuracy"] <= 1 and 0.8 < r["clean"]["accuracy"] <= 1


def test_soak_scores_are_the_evaluations():
    """Accuracy and F1 as scikit-learn's; false free the share of hazard pixels called free (the
    evaluation's safety figure), not of all not-free pixels."""
    from types import SimpleNamespace

    import numpy as np
    import torch
    from sklearn.metrics import accuracy_score, f1_score

    from fusionnet.eval.soak import counts, scores

    g = torch.Generator().manual_seed(0)
    free, gt = torch.rand(20, 30, generator=g) > 0.4, torch.rand(20, 30, generator=g) > 0.5
    inst = torch.zeros(20, 30, dtype=torch.long)
    inst[:5, :6] = 1  # a hazard: 30 pixels, 4 x 6 of them called free below
    free[:4, :6], free[4, :6] = True, False
    s = scores(counts(free, SimpleNamespace(gt_free=gt, gt_instance=inst)))
    assert s["accuracy"] == pytest.approx(accuracy_score(gt.flatten(), free.flatten()))
    assert s["f1"] == pytest.approx(f1_score(gt.flatten(), free.flatten()))
    assert s["false_free"] == pytest.approx(24 / 30)
    assert np.isnan(scores(counts(free, SimpleNamespace(gt_free=gt, gt_instance=None)))["false_free"])


def test_soak_settings_are_checked(scenes):
    for kw, msg in (({"frames": 0}, "frames must be"), ({"block": 0}, "block must be"), ({"p_fault": 1.5}, "p_fault")):
        with pytest.raises(ValueError, match=msg):
            soak(lambda: None, scenes, **kw)


def test_heap_in_use_follows_an_allocation_and_its_release():
    """:func:`heap_mb` (the soak's leak measure) against a 48 MiB block allocated and freed with the C
    library's own malloc / free: it rises by the block while held and falls back after."""
    import ctypes
    import math
    import sys

    if not sys.platform.startswith("linux"):
        pytest.skip("glibc only")
    libc = ctypes.CDLL("libc.so.6")
    if not hasattr(libc, "mallinfo2"):
        pytest.skip("glibc < 2.33 has no mallinfo2")
    libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    before = heap_mb()
    block = libc.malloc(48 << 20)
    ctypes.memset(block, 1, 48 << 20)
    held = heap_mb()
    libc.free(block)
    after = heap_mb()
    assert not math.isnan(before)
    assert 47 < held - before < 49 and abs(after - before) < 1, (before, held, after)
