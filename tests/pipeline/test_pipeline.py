"""``fusionnet.Pipeline``: the evaluation's ``fusion:probabilistic`` as one call per frame."""

import numpy as np
import pytest
import torch
import yaml
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from fusionnet import Pipeline
from fusionnet.config import CONFIG_DIR, PROJECT_ROOT
from fusionnet.data.sequence import Sequence
from fusionnet.data.sim.simulate import simulate_sequence
from fusionnet.data.sweeps import render_history, sequence_stream, sequence_sweeps
from fusionnet.densify.contract import noise_variance
from fusionnet.eval.context import FrameContext, SequenceState
from fusionnet.eval.online_methods import ProbabilisticFusion
from fusionnet.geometry import EquirectangularCamera, Extrinsics
from fusionnet.pipeline import default_densifier, shipped_fusion
from fusionnet.train.detectors import Detectors


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    root = simulate_sequence(6, tmp_path_factory.mktemp("s") / "s6", frames=4, width=128, height=64)
    render_history(root)
    return Sequence(root)


def test_defaults_are_the_shipped_configs():
    """The Pipeline's online state is built from configs/ogm/default.yaml (read, not copied)."""
    ogm = yaml.safe_load((PROJECT_ROOT / "configs" / "ogm" / "default.yaml").read_text())
    online = ogm["online"]
    pipe = Pipeline(EquirectangularCamera(64, 32), Extrinsics(torch.eye(4)), h_l=0.6)
    mem = pipe.online.memory
    assert (mem.window, mem.decay) == (online["memory"]["window"], online["memory"]["decay"])
    assert pipe.online.image_model == online["image_model"]
    det = pipe.online.detector
    if online["image_model"] == "conv":
        assert (det.stride, det.steps, det.lr, det.warmup) == tuple(
            online["conv"][k] for k in ("stride", "steps", "lr", "warmup")
        )
    assert (pipe.online.label_free, pipe.online.label_occupied) == (online["label_free"], online["label_occupied"])
    assert pipe.online.spec.resolution == ogm["resolution"]
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        gp = instantiate(compose("eval", overrides=["densifier=gp"]).densifier)
    ref = default_densifier()
    assert str(gp) == str(ref) and all(
        torch.equal(a, b) for a, b in zip(gp.state_dict().values(), ref.state_dict().values(), strict=False)
    )


def test_pipeline_equals_the_evaluation_path(seq):
    """The same P(free) as the evaluation's rows, frame after frame (state carried across calls)."""
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=["method=[fusion_probabilistic]"])
    method = instantiate(cfg.method.fusion_probabilistic)
    assert isinstance(method, ProbabilisticFusion)
    method.models = {"calibrated": shipped_fusion("calibrated"), "safe": shipped_fusion("safe")}
    state = SequenceState(sequence_sweeps(seq))  # the evaluation's sweeps, frames' own included
    pipe = Pipeline.for_sequence(seq, depth_rows="all", overlap=False)
    side = Pipeline.for_sequence(seq, depth_rows="all")  # the online step beside the densifier (default)
    fast = Pipeline.for_sequence(seq)  # the default: depth on the floor's rows only
    steps = 0
    for _, f, history in sequence_stream(seq):
        ctx = FrameContext(f, {"gp": default_densifier()}, Detectors(), sequence=state)
        ref = method.masks(ctx)
        mine = pipe.run(f, history)
        quick = fast.run(f, history)
        beside = side.run(f, history)
        steps += 1
        assert torch.equal(beside.p_free, mine.p_free) and torch.equal(beside.p_image, mine.p_image)
        assert torch.allclose(mine.p_free, ctx.probabilities["fusion:probabilistic"], atol=1e-6)
        assert torch.equal(mine.free, ref["fusion:probabilistic"])
        k = fast.depth_start(f)
        assert 0 < k < f.grey.shape[0] and bool((mine.zone[:k] < 0).all())  # no floor pixel above k
        assert bool(torch.isnan(quick.depth[:k]).all()) and torch.allclose(quick.depth[k:], mine.depth[k:], atol=5e-3)
        assert float((quick.free != mine.free).float().mean()) < 1e-3
        assert set(mine.ms) == {"align", "densify", "memory", "image", "fusion", "total"}
    assert steps == len(seq) and (mine.zone == 0).any() and mine.variance is not None and (mine.variance > 0).all()


def test_the_fusion_fit_builds_its_rows_from_the_pipelines_step(seq):
    """The fit's design rows equal those of the pipeline's sources, frame after frame."""
    from fusionnet.fsd.fusion_model import design
    from fusionnet.train.fusion import design_rows

    pipe = Pipeline.for_sequence(seq, depth_rows="all")
    gp = default_densifier()
    frames = [seq.load(i) for i in range(len(seq))]

    def depth_of(f):
        with torch.inference_mode():
            d, v = gp(f.grey[None, None], f.sparse[None, None])
        return d[0, 0], v[0, 0], noise_variance(gp)

    fit = design_rows(frames, sequence_sweeps(seq), pipe._default_online(), depth_of, pipe.tau)
    n = 0
    for (_, f, history), (_, x, idx) in zip(sequence_stream(seq), fit, strict=True):
        out = pipe.run(f, history)
        x_ref, idx_ref = design(out.fusion_sources, out.zone)
        assert torch.equal(idx, idx_ref) and torch.equal(x, x_ref)
        n += 1
    assert n == len(seq) > 1


def test_the_pipeline_checks_its_densifiers_output(seq):
    """The Pipeline calls its densifier through the densifier contract's check (a NaN depth is one
    error naming the densifier, not a wrong free-space map)."""
    from tests.densify.test_contract import BadDetail

    f = seq.load(0)
    pipe = Pipeline(f.camera, f.extrinsics, h_l=f.h_l, densifier=BadDetail())
    with pytest.raises(ValueError, match="densifier BadDetail.*non-finite depths"):
        pipe.run(f)


def test_plain_call_and_bad_input(seq):
    f = seq.load(0)
    pipe = Pipeline(f.camera, f.extrinsics, h_l=f.h_l, fusion="safe")
    out = pipe(f.rgb, f.points.numpy(), time=0.0, pose=f.pose)
    assert out.p_free.shape == f.grey.shape and out.free.dtype == torch.bool
    assert 0 <= float(out.p_free.min()) and float(out.p_free.max()) <= 1
    with pytest.raises(ValueError, match="image must be"):
        pipe(f.rgb[:10], f.points, time=0.1)
    with pytest.raises(ValueError, match=r"points must be a float \(N, 3\)"):
        pipe(f.rgb, f.points[:, :2], time=0.1)
    assert "clock reset" in pipe(f.rgb, f.points, time=-1.0).status.reset  # docs/stream_faults.md
    with pytest.raises(ValueError, match="time must be a finite"):
        pipe(f.rgb, f.points, time=float("nan"))
    with pytest.raises(ValueError, match="pose must be"):
        pipe(f.rgb, f.points, time=0.2, pose=np.eye(3))
    small = f.camera.resized(f.camera.width // 2, f.camera.height // 2)
    with pytest.raises(ValueError, match="one pipeline per camera"):
        Pipeline(small, f.extrinsics, h_l=f.h_l).run(f)
    with pytest.raises(ValueError, match="unknown fusion"):
        Pipeline(f.camera, f.extrinsics, h_l=0.6, fusion="bold")
    for bad in (float("nan"), None, "0.6", True, -1.0, np.ones(2)):  # None raised a TypeError in math.isfinite
        with pytest.raises(ValueError, match="h_l must be a number > 0"):
            Pipeline(f.camera, f.extrinsics, h_l=bad)
        if bad is not None:
            with pytest.raises(ValueError, match="h_c must be a number > 0"):
                Pipeline(f.camera, f.extrinsics, h_l=0.6, h_c=bad)
    pipe.reset()
    assert pipe(f.rgb, f.points, time=-1.0).p_free.shape == f.grey.shape  # a new drive starts anywhere


def test_settings_as_one_object_or_single_keywords():
    """``Pipeline(settings=PipelineSettings(...))`` and the single keywords give the same settings;
    each is checked when built, an unknown or renamed keyword is named."""
    from fusionnet.pipeline import PipelineSettings

    cam, ext = EquirectangularCamera(64, 32), Extrinsics(torch.eye(4))
    a = Pipeline(cam, ext, h_l=0.6, settings=PipelineSettings(depth_rows="all", threshold=0.7))
    b = Pipeline(cam, ext, h_l=0.6, depth_rows="all", threshold=0.7)
    c = Pipeline(cam, ext, h_l=0.6, settings={"depth_rows": "all"}, threshold=0.7)
    assert a.settings == b.settings == c.settings == PipelineSettings(0.05, 0.7, "all", False)
    assert (b.depth_rows, b.threshold, b.tau, b.overlap) == ("all", 0.7, 0.05, False)
    for bad, msg in (({"threshold": 1.0}, r"threshold must lie in \(0, 1\)"),
                     ({"threshold": 0}, "threshold must be a number > 0"),
                     ({"tau": -0.1}, "tau must be a number > 0"),
                     ({"depth_rows": "some"}, "depth_rows must be 'floor' or 'all'"),
                     ({"overlap": 1}, "overlap must be true or false"),
                     ({"treshold": 0.5}, r"unknown pipeline setting\(s\) \['treshold'\]")):  # fmt: skip
        with pytest.raises(ValueError, match=msg):
            Pipeline(cam, ext, h_l=0.6, **bad)
    with pytest.raises(TypeError, match=r"is Pipeline\(online=\.\.\.\) now"):
        Pipeline(cam, ext, h_l=0.6, online_settings={"selfsup": {"k": 5}})
    assert Pipeline(cam, ext, h_l=0.6, online={"selfsup": {"k": 5}}).online.detector.k == 5


@pytest.mark.parametrize(
    "kw, error, message",
    [
        ({"lidar": "vlp16"}, TypeError, "lidar must be a LidarModel"),  # was replace()'s TypeError
        ({"device": "gpu"}, ValueError, "device must be a torch device"),  # was torch's list of 20 types
        ({"densifier": "gp"}, TypeError, "densifier must be a densifier module"),  # was 'str' has no 'to'
        ({"fusion": 3}, TypeError, "fusion must be 'calibrated', 'safe' or a FusionModel"),  # was accepted
        ({"online": 5}, TypeError, "online must be an OnlineFreeSpace"),  # was 'int' is not iterable
        ({"settings": 5}, ValueError, "pipeline must be a PipelineSettings or a mapping of its fields"),  # the same
    ],
)
def test_a_wrong_constructor_argument_is_one_clear_error(kw, error, message):
    cam, ext = EquirectangularCamera(64, 32), Extrinsics(torch.eye(4))
    with pytest.raises(error, match=message):
        Pipeline(cam, ext, h_l=0.6, **kw)


@pytest.mark.skipif(torch.cuda.is_available(), reason="the refusal is for a machine without CUDA")
def test_a_cuda_device_without_cuda_is_refused_in_one_line():
    cam, ext = EquirectangularCamera(64, 32), Extrinsics(torch.eye(4))
    with pytest.raises(ValueError, match="CUDA is not available on this machine"):  # was an AssertionError
        Pipeline(cam, ext, h_l=0.6, device="cuda")


def test_wrong_sweeps_times_and_poses_are_one_clear_error(seq):
    """``add_sweep`` with a pose that is not 4 x 4 was accepted and dropped later as 'pose not
    finite'; a time of None was float()'s TypeError; ``run`` of something that is no Frame an
    AttributeError. A NaN time or pose stays a stream fault (the sweep is dropped and listed)."""
    cam, ext = EquirectangularCamera(64, 32), Extrinsics(torch.eye(4))
    pipe = Pipeline(cam, ext, h_l=0.6)
    pts = np.random.default_rng(0).normal(size=(500, 3)).astype(np.float32) * 3
    rgb = np.random.default_rng(1).integers(0, 255, (32, 64, 3)).astype(np.uint8)
    with pytest.raises(ValueError, match=r"pose must be a 4 x 4 matrix, got shape \(3, 3\)"):
        pipe.add_sweep(pts, 0.05, np.eye(3))
    with pytest.raises(ValueError, match="pose must be a 4 x 4 matrix of numbers"):
        pipe.add_sweep(pts, 0.05, [["a"] * 4] * 4)
    for bad in (None, "0.05", True):
        with pytest.raises(ValueError, match="time must be a number of seconds"):
            pipe.add_sweep(pts, bad)
        with pytest.raises(ValueError, match="time must be a finite number of seconds"):
            pipe(rgb, pts, time=bad if bad is not None else float("nan"))
    pipe.add_sweep(pts, float("nan"))  # a stream fault, not an error: dropped and listed
    assert pipe(rgb, pts, time=0.1).status.dropped == ("time not finite",)
    with pytest.raises(TypeError, match="run takes a fusionnet.data.Frame, got str"):
        pipe.run("frame")
    f = seq.load(0)
    with pytest.raises(TypeError, match="sweeps must be a list of fusionnet.data.sweeps.Sweep"):
        Pipeline(f.camera, f.extrinsics, h_l=f.h_l).run(f, None)
