"""A killed import resumes: the frames it wrote are kept (not read again), the rest are added, and
the sequence equals an uninterrupted import; a full disk stops an import instead of skipping frames."""

import errno
import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from fusionnet.data.readers.importers import write_frames
from fusionnet.data.sequence import Sequence

MAKE = textwrap.dedent(
    """
    import numpy as np, torch
    from fusionnet.data.frame import Frame
    from fusionnet.geometry.extrinsics import Extrinsics
    from fusionnet.geometry.pinhole import PinholeCamera

    CAM = PinholeCamera(torch.tensor([[40.0, 0, 32], [0, 40.0, 24], [0, 0, 1]], dtype=torch.float64), 64, 48)
    EXT = Extrinsics(torch.eye(4, dtype=torch.float64))

    def frame(name):
        rng = np.random.default_rng(int(name))
        pts = torch.from_numpy(rng.uniform([-2, -2, 2], [2, 2, 6], (500, 3)).astype(np.float32))
        return Frame(pts, rng.integers(0, 255, (48, 64, 3), dtype=np.uint8), CAM, EXT, name=name)
    """
)
KILLED = MAKE + textwrap.dedent(
    """
    import os, signal, sys
    from fusionnet.data.readers.importers import write_frames

    def load(name):
        if name == "3":
            os.kill(os.getpid(), signal.SIGKILL)  # killed while reading the fourth frame
        return frame(name)

    write_frames([(str(i), lambda i=i: load(str(i))) for i in range(6)], sys.argv[1], {"source": "test"})
    """
)


def _frames(loaded):
    scope: dict = {}
    exec(MAKE, scope)

    def load(name):
        loaded.append(name)
        return scope["frame"](name)

    return [(str(i), lambda i=i: load(str(i))) for i in range(6)]


def test_killed_import_resumes(tmp_path):
    out = tmp_path / "seq"
    res = subprocess.run([sys.executable, "-c", KILLED, str(out)], capture_output=True, text=True, timeout=120)
    assert res.returncode == -9 and not out.exists()
    loaded: list[str] = []
    report = write_frames(_frames(loaded), out, {"source": "test"})
    assert report.resumed == ["0", "1", "2"] and report.written == ["3", "4", "5"] and loaded == ["3", "4", "5"]
    whole = tmp_path / "whole"
    write_frames(_frames([]), whole, {"source": "test"})
    a, b = Sequence(out), Sequence(whole)
    assert len(a) == len(b) == 6
    for i in range(6):
        fa, fb = a.load(i), b.load(i)
        assert np.array_equal(fa.rgb, fb.rgb) and np.array_equal(fa.points.numpy(), fb.points.numpy())
    assert json.loads((out / "manifest.json").read_text())["frames"][2]["source"] == "2"
    assert not list(tmp_path.glob(".seq.partial-*")) and not (out / "progress.json").exists()


def test_a_full_disk_stops_the_import(tmp_path):
    scope: dict = {}
    exec(MAKE, scope)

    def full():
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "x.png"))

    frames = [("0", lambda: scope["frame"]("0")), ("1", full), ("2", lambda: scope["frame"]("2"))]
    with pytest.raises(OSError, match="No space left"):
        write_frames(frames, tmp_path / "seq", {"source": "test"})
    assert not (tmp_path / "seq").exists() and not list(tmp_path.glob(".seq.partial-*"))
