"""A user mistake is one line and exit 2 before torch (or anything heavy) is imported: each command
checks its arguments, paths and settings first. Measured: ``python -X importtime`` lists every module
the command imported; torch must not be among them, and the wall time stays small."""

import os
import subprocess
import sys
import time

import pytest

BIN = os.path.dirname(sys.executable)
HYDRA_COMMANDS = ("fusionnet-eval", "fusionnet-train", "fusionnet-densify", "fusionnet-simulate", "fusionnet-fit")


def _mistakes(tmp):
    pcd = tmp / "clouds"
    pcd.mkdir()
    (pcd / "a.pcd").write_bytes(b"")
    return [
        (["fusionnet-eval", "threads=two"], "threads must be a positive integer or 'auto'"),
        (["fusionnet-eval", "data=sequence", f"data.path={tmp}/none"], "not a sequence folder (no manifest.json)"),
        (["fusionnet-eval", "data=kitti_object", f"paths.data_dir={tmp}/none"], "data.reader.root: not found"),
        (["fusionnet-train", "threads=0"], "threads must be a positive integer"),
        (["fusionnet-densify", "threads=two"], "threads must be a positive integer"),
        (["fusionnet-simulate", "scenario=9", f"out={tmp}/sim"], "scenario must be 1-6 or 'all', got 9"),
        (["fusionnet-fit", "name=a", "out=b.yaml"], "give exactly one of name=<config name> or out=<yaml path>"),
        (["fusionnet-fit", "data.holdout=blocks", "out=b.yaml"], "data.holdout=blocks (image tiles) cannot be fitted"),
        (["fusionnet-fit", "data.ring_offset=1", "out=b.yaml"], "data.ring_offset must be 0"),
        (["fusionnet-import", "pcd", f"{tmp}/none", f"{tmp}/seq"], "source not found"),
        (["fusionnet-import", "pcd", str(pcd), f"{tmp}/seq"], "calibration (calib.json: K, width, height"),
        (
            ["fusionnet-calib", "--intrinsics", f"{tmp}/k.yaml", "--extrinsics", f"{tmp}/t.txt", "out=c.json"],
            "intrinsics file not found",
        ),  # fmt: skip
        (["fusionnet-run", f"{tmp}/none", "--out", f"{tmp}/run"], "not a sequence folder (no manifest.json)"),
        (["fusionnet-run", f"{tmp}/none", "--out", f"{tmp}/run", "--threads", "two"], "threads must be"),
        (["fusionnet-view", f"{tmp}/none"], "not a sequence folder (no manifest.json)"),
        (["fusionnet-report", f"{tmp}/none"], "no such sweep folder"),
    ]


@pytest.mark.parametrize("case", range(16))
def test_a_mistake_is_one_line_before_torch_is_imported(tmp_path, case):
    args, needle = _mistakes(tmp_path)[case]
    t0 = time.perf_counter()
    if args[0] in HYDRA_COMMANDS:
        args = [*args, f"hydra.run.dir={tmp_path}/hydra"]
    res = subprocess.run([sys.executable, "-X", "importtime", os.path.join(BIN, args[0]), *args[1:]],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    wall = time.perf_counter() - t0
    imported = [ln.rsplit("|", 1)[1].strip() for ln in res.stderr.splitlines() if ln.startswith("import time:")]
    said = [ln for ln in res.stderr.splitlines() if not ln.startswith("import time:") and ln.strip()]
    assert res.returncode == 2 and len(said) == 1 and needle in said[0], res.stderr[-1500:]
    heavy = sorted({m for m in imported if m.split(".")[0] in ("torch", "lightning", "kornia", "cv2", "sklearn")})
    assert not heavy, f"{args[0]} imported {heavy[:5]} before refusing"
    assert wall < 5.0, f"{args[0]}: {wall:.2f} s"  # import tracing itself slows the start; torch alone is ~3.5 s
