"""``fusionnet-densify``: one well-formed file per frame, resumable, and 2 processes write the same
files as 1."""

import os
import subprocess
import sys

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from fusionnet.cli.densify_dataset import densify_dataset, safe_name
from fusionnet.config import CONFIG_DIR
from fusionnet.data.sequence import Sequence
from fusionnet.data.sim.simulate import simulate_sequence


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    return simulate_sequence(4, tmp_path_factory.mktemp("s") / "s4", frames=2, width=128, height=64)


def _cfg(seq, out, *extra):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        return compose(
            "densify",
            overrides=["data=sequence", f"data.path={seq}", f"out={out}", "trainer.enable_progress_bar=false", *extra],
        )


def test_files_well_formed_and_resumable(seq, tmp_path):
    out = tmp_path / "dense"
    res = densify_dataset(_cfg(seq, out, "densifier=gp"))
    n = len(Sequence(seq))
    assert res["densified"] == n and res["skipped"] == 0 and len(res["files"]) == n
    f0 = Sequence(seq).load(0)
    with np.load(out / f"{safe_name(f0.name)}.npz") as z:
        assert set(z.files) == {"depth", "variance", "densifier", "input", "fusionnet"}
        assert z["depth"].dtype == np.float32 and z["depth"].shape == (64, 128) == z["variance"].shape
        assert np.isfinite(z["depth"]).all() and (z["variance"] >= 0).all()
    first = (out / res["files"][0]).stat().st_mtime_ns
    (out / res["files"][1]).unlink()  # as if the run had been killed before this frame
    again = densify_dataset(_cfg(seq, out, "densifier=gp"))
    assert again["densified"] == 1 and again["skipped"] == n - 1
    assert (out / res["files"][0]).stat().st_mtime_ns == first  # kept, not rewritten
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary file left
    nv = densify_dataset(_cfg(seq, tmp_path / "nearest", "densifier=nearest"))
    with np.load(tmp_path / "nearest" / nv["files"][0]) as z:
        assert np.isnan(z["variance"]).all()  # a method without a variance


def test_another_writers_temporary_is_not_a_written_file(seq, tmp_path):
    """A live writer's hidden temporary (``.<name>.partial-<pid>.npz``; here this process's, which
    the stale sweep keeps) is neither listed nor read: pathlib's ``*.npz`` matches it, and in a
    two-process run the other rank renamed it between the listing and the ``stat``."""
    out = tmp_path / "dense"
    out.mkdir()
    live = out / f".frame_x.partial-{os.getpid()}.npz"
    live.write_bytes(b"being written")
    res = densify_dataset(_cfg(seq, out, "densifier=nearest"))
    assert res["files"] and not [f for f in res["files"] if f.startswith(".")], res["files"]
    assert live.exists()  # a live writer's temporary stays


@pytest.mark.slow
def test_two_processes_write_the_same_files_as_one(seq, tmp_path):
    one = tmp_path / "one"
    densify_dataset(_cfg(seq, one, "densifier=dct"))
    exe = os.path.join(os.path.dirname(sys.executable), "fusionnet-densify")
    two = tmp_path / "two"
    cmd = [exe, "data=sequence", f"data.path={seq}", f"out={two}", "densifier=dct", "trainer=ddp",
           "trainer.enable_progress_bar=false", f"hydra.run.dir={tmp_path / 'h'}"]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "MEMBER: 2/2" in res.stdout + res.stderr
    names = sorted(p.name for p in one.glob("*.npz"))
    assert names == sorted(p.name for p in two.glob("*.npz")) and len(names) >= 2
    for name in names:
        with np.load(one / name) as a, np.load(two / name) as b:
            assert np.array_equal(a["depth"], b["depth"]) and np.array_equal(
                a["variance"], b["variance"], equal_nan=True
            )


def test_reader_frames_are_loaded_lazily_and_resume(tmp_path):
    from tests.conftest import KITTI_ROOT, need

    need(KITTI_ROOT)
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(
            "densify",
            overrides=[
                "data=kitti_object",
                "data.frames=[000001]",
                "densifier=nearest",
                f"out={tmp_path / 'k'}",
                "trainer.enable_progress_bar=false",
            ],
        )
    first = densify_dataset(cfg)
    assert first["densified"] == 1 and first["files"] == ["kitti_000001.npz"]
    mtime = (tmp_path / "k" / "kitti_000001.npz").stat().st_mtime_ns
    again = densify_dataset(cfg)  # the name is known only once loaded: skipped before densifying
    assert again["densified"] == 0 and again["skipped"] == 1
    assert (tmp_path / "k" / "kitti_000001.npz").stat().st_mtime_ns == mtime
