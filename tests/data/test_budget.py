"""Bounded reads: a small file cannot make a reader allocate what its headers declare, and the
silent-wrong-data cases of the readers are refused with the file named."""

import io
import json
import os
import struct
import subprocess
import sys
import textwrap
import zipfile
import zlib

import numpy as np
import pytest

from fusionnet.data.budget import check_image_bytes, image_size, load_npz, npz_headers
from fusionnet.data.frame import read_image_rgb
from fusionnet.data.readers.kitti import read_kitti_calib
from fusionnet.data.readers.pcd import read_pcd
from fusionnet.data.sequence import Sequence
from fusionnet.fsd.svm import HOGSVMDetector


def npy_header(shape, dtype="<f8") -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": dtype, "fortran_order": False, "shape": shape})
    return buf.getvalue()


def lying_npz(path, name="xyz", shape=(10**9, 3)):
    """An .npz whose member header declares ``shape`` (GBs) but holds a few bytes."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr(f"{name}.npy", npy_header(shape) + b"\0" * 64)
    return path


def zeros_npz(path, members: dict[str, int]):
    """An .npz of real, highly compressible zero arrays of the given byte sizes (written in chunks)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for name, nbytes in members.items():
            n = nbytes // 8
            with zf.open(f"{name}.npy", "w", force_zip64=True) as fh:
                fh.write(npy_header((n,)))
                chunk = bytes(1 << 20)
                for left in range(n * 8, 0, -len(chunk)):
                    fh.write(chunk[: min(left, len(chunk))])
    return path


def png_header(width, height) -> bytes:
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    chunk = lambda kind, data: struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))  # noqa: E731
    return (
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 1000)) + chunk(b"IEND", b"")
    )


def test_headers_read_without_loading(tmp_path):
    p = tmp_path / "a.npz"
    np.savez(p, xyz=np.zeros((5, 3), np.float32), ring=np.arange(5, dtype=np.uint8))
    heads = npz_headers(p)
    assert heads["xyz"] == ((5, 3), np.dtype("float32")) and heads["ring"][0] == (5,)
    assert set(load_npz(p, 1000, ("xyz",))) == {"xyz"}  # members not asked for are never decompressed
    with pytest.raises(ValueError, match="declares 1000000000 bytes"):
        npz_headers(lying_npz(tmp_path / "b.npz", shape=(125_000_000,)))
    with pytest.raises(ValueError, match=r"a.npz: arrays .* more than this reader allows"):
        load_npz(p, 10)
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with zipfile.ZipFile(tmp_path / "obj.npz", "w") as zf:
        zf.write(tmp_path / "obj.npy", "obj.npy")
    with pytest.raises(ValueError, match="Python objects"):
        npz_headers(tmp_path / "obj.npz")


def test_image_headers(tmp_path):
    assert image_size(png_header(640, 480)) == (640, 480)
    import cv2

    ok, jpg = cv2.imencode(".jpg", np.zeros((37, 53, 3), np.uint8))
    assert image_size(jpg.tobytes()) == (53, 37)
    ok, bmp = cv2.imencode(".bmp", np.zeros((7, 9, 3), np.uint8))
    assert image_size(bmp.tobytes()) == (9, 7)
    (tmp_path / "big.png").write_bytes(png_header(20000, 20000))
    with pytest.raises(ValueError, match="big.png: image header declares 20000 x 20000 pixels"):
        read_image_rgb(tmp_path / "big.png")
    with pytest.raises(ValueError, match="truncated PNG"):
        check_image_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 4, "x.png")


def test_ascii_pcd_integers_are_range_checked(tmp_path):
    head = "VERSION .7\nFIELDS x y z ring\nSIZE 4 4 4 {s}\nTYPE F F F {t}\nCOUNT 1 1 1 1\n"
    head += "WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n"
    cases = [(1, "U", "300"), (1, "U", "-1"), (4, "U", "1e12"), (2, "I", "2.5"), (1, "I", "200")]
    for size, kind, value in cases:
        (tmp_path / "a.pcd").write_text(head.format(s=size, t=kind) + f"1 2 3 7\n1 2 3 {value}\n")
        with pytest.raises(ValueError, match=r"a.pcd: ASCII field 'ring' .*data row 2"):
            read_pcd(tmp_path / "a.pcd")
    (tmp_path / "a.pcd").write_text(head.format(s=2, t="U") + "1 2 3 7\n1 2 3 65535\n")
    assert read_pcd(tmp_path / "a.pcd")["ring"].tolist() == [7, 65535]


def test_compressed_body_labelled_binary_is_refused(tmp_path):
    n, raw = 3, bytes(3 * 16)
    comp = b"".join(bytes([len(raw[i : i + 32]) - 1]) + raw[i : i + 32] for i in range(0, len(raw), 32))  # LZF literals
    body = np.array([len(comp), len(raw)], "<u4").tobytes() + comp
    head = (
        f"VERSION .7\nFIELDS x y z ring\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\nWIDTH {n}\nHEIGHT 1\nPOINTS {n}\n"
    )
    (tmp_path / "c.pcd").write_bytes((head + "DATA binary_compressed\n").encode() + body)
    assert read_pcd(tmp_path / "c.pcd")["x"].tolist() == [0, 0, 0]
    (tmp_path / "b.pcd").write_bytes((head + "DATA binary\n").encode() + body)
    with pytest.raises(ValueError, match="b.pcd: header says DATA binary but the data is a binary_compressed"):
        read_pcd(tmp_path / "b.pcd")


def test_svm_with_nan_arrays_is_refused(tmp_path):
    keys = ["sv", "dual", "intercept", "gamma", "a", "b"]
    arrays = {f"fold0_{k}": np.full(3, np.nan) for k in keys}
    np.savez(tmp_path / "svm.npz", format=np.str_("fusionnet-hog-svm-v1"), meta_keys=np.array(["patch", "n_folds"]),
             meta=np.array([16.0, 1.0]), **arrays)  # fmt: skip
    with pytest.raises(ValueError, match="svm.npz: not a saved HOGSVMDetector"):
        HOGSVMDetector.load(tmp_path / "svm.npz")


def test_non_utf8_calibration_names_the_file(tmp_path):
    (tmp_path / "calib.txt").write_bytes(b"P2: 1 0 0 0 \xff\xfe 0 1\n")
    with pytest.raises(ValueError, match=r"calib.txt: not a UTF-8 calibration file \(byte 12"):
        read_kitti_calib(tmp_path / "calib.txt")


def test_ground_truth_of_strings_is_refused(tmp_path):
    from fusionnet.data.sim.simulate import simulate_sequence

    seq = simulate_sequence(1, tmp_path / "s", frames=1, width=32, height=16)
    gt = seq / "gt" / "000000.npz"
    np.savez(gt, range=np.full((16, 32), "x"), free=np.zeros((16, 32), bool))
    with pytest.raises(ValueError, match=r"ground truth 'range' is \(16, 32\) <U1"):
        Sequence(seq).load(0)


HOSTILE = textwrap.dedent(
    """
    import resource, sys, pathlib
    import fusionnet.data, fusionnet.fsd.svm, fusionnet.densify  # the bare import
    from fusionnet.data.sequence import _lidar_from_npz
    from fusionnet.data.frame import read_image_rgb
    from fusionnet.data.readers.pcd import read_pcd
    from fusionnet.fsd.svm import HOGSVMDetector
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    readers = {".npz": _lidar_from_npz, ".png": read_image_rgb, ".jpg": read_image_rgb, ".pcd": read_pcd}
    refused = 0
    for p in sorted(pathlib.Path(sys.argv[1]).iterdir()):
        read = HOGSVMDetector.load if p.name.startswith("svm") else readers[p.suffix]
        try:
            read(p)
        except ValueError:
            refused += 1
    print(refused, (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base) / 1024)
    """
)


def test_hostile_files_stay_within_200_mb(tmp_path):
    d = tmp_path / "hostile"
    d.mkdir()
    rng = np.random.default_rng(0)
    for i in range(15):  # members declaring GBs
        lying_npz(d / f"lidar_lie{i}.npz", name=["xyz", "d", "ring", "junk"][i % 4], shape=(int(10 ** (8 + i % 3)), 3))
        lying_npz(d / f"svm_lie{i}.npz", name=f"fold0_{['sv', 'dual', 'meta'][i % 3]}", shape=(10**9,))
    for i in range(4):  # real compressed zeros: 300 MB of points, or a 1 GB junk member beside good points
        zeros_npz(d / f"lidar_zeros{i}.npz", {"xyz": 300 << 20} if i % 2 else {"junk": 1 << 30})
    for i in range(10):
        (d / f"img{i}.png").write_bytes(png_header(20000 + i, 20000))
        sof = b"\xff\xc0" + struct.pack(">HBHHB", 11, 8, 60000, 60000 - i, 1) + b"\x01\x11\x00"
        (d / f"img{i}.jpg").write_bytes(b"\xff\xd8" + sof + bytes(rng.integers(0, 255, 100, dtype=np.uint8)))
    for i in range(8):
        head = f"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {10**9 + i}\nHEIGHT 1\n"
        (d / f"cloud{i}.pcd").write_bytes(
            f"{head}POINTS {10**9 + i}\nDATA {['binary', 'binary_compressed'][i % 2]}\n".encode() + b"\0" * 64
        )
    files = list(d.iterdir())
    assert len(files) >= 50
    res = subprocess.run([sys.executable, "-c", HOSTILE, str(d)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    refused, peak_mb = res.stdout.split()
    print(f"hostile files: {len(files)}, refused {refused}, peak RSS above the bare import {peak_mb} MB")
    assert int(refused) == len(files), res.stdout  # a clear ValueError each (a junk-only cloud has no points)
    assert float(peak_mb) <= 200, f"peak RSS {peak_mb} MB above the bare import"


def test_densify_records_what_wrote_each_file(tmp_path):
    from hydra import compose, initialize_config_dir

    from fusionnet.cli.densify_dataset import densify_dataset, provenance
    from fusionnet.config import CONFIG_DIR
    from fusionnet.data.sim.simulate import simulate_sequence

    seq = simulate_sequence(4, tmp_path / "s", frames=2, width=64, height=32)

    def run(densifier):
        with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
            over = ["data=sequence", f"data.path={seq}", f"out={tmp_path / 'd'}", f"densifier={densifier}"]
            cfg = compose("densify", overrides=[*over, "trainer.enable_progress_bar=false"])
        return densify_dataset(cfg)

    n = len(Sequence(seq))
    first = run("nearest")
    assert first["densified"] == n
    stamps = {n: provenance(tmp_path / "d" / n) for n in first["files"]}
    assert run("nearest")["densified"] == 0  # same densifier, same input: kept
    again = run("gp")  # another densifier into the same folder: recomputed, not "already there"
    assert again["densified"] == n and again["replaced"] == n
    for n in first["files"]:
        new = provenance(tmp_path / "d" / n)
        assert new[0] != stamps[n][0] and new[1] == stamps[n][1]
        with np.load(tmp_path / "d" / n) as z:
            assert np.isfinite(z["variance"]).all()  # gp's variance, not nearest's NaN
    assert json.dumps(sorted(again["files"])) == json.dumps(sorted(first["files"]))
    assert not [p for p in (tmp_path / "d").iterdir() if p.name.startswith(".")]


def test_budget_limits_are_overridable(tmp_path, monkeypatch):
    p = tmp_path / "a.npz"
    np.savez(p, xyz=np.zeros((1000, 3)))
    monkeypatch.setenv("FUSIONNET_MAX_POINTS", "10")
    from fusionnet.data.sequence import _lidar_from_npz

    with pytest.raises(ValueError, match="FUSIONNET_MAX_POINTS"):
        _lidar_from_npz(p)
    monkeypatch.setenv("FUSIONNET_MAX_POINTS", "ten")
    with pytest.raises(ValueError, match="FUSIONNET_MAX_POINTS='ten' is not an integer"):
        _lidar_from_npz(p)
    monkeypatch.delenv("FUSIONNET_MAX_POINTS")
    assert _lidar_from_npz(p)[0].shape == (1000, 3)
    assert os.environ.get("FUSIONNET_MAX_POINTS") is None


def test_stale_temporaries_of_killed_runs_are_removed(tmp_path):
    from fusionnet.data.sequence import SequenceWriter
    from fusionnet.geometry.equirectangular import EquirectangularCamera
    from fusionnet.geometry.extrinsics import Extrinsics

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        for pid in (dead.pid, live.pid):
            (tmp_path / f".seq.partial-{pid}" / "images").mkdir(parents=True)
        (tmp_path / f".other.partial-{dead.pid}").mkdir()
        w = SequenceWriter(tmp_path / "seq", EquirectangularCamera(8, 4), Extrinsics(np.eye(4)))
        w.abort()
        left = sorted(p.name for p in tmp_path.iterdir())
        assert left == sorted([f".seq.partial-{live.pid}", f".other.partial-{dead.pid}"])  # live and unrelated kept
    finally:
        live.kill()


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("R0_rect", "0 0 0 0 0 0 0 0 0", "R0_rect's rotation is not rigid"),
        ("Tr_velo_to_cam", "2 0 0 0 0 2 0 0 0 0 2 0", "Tr_velo_to_cam's rotation is not rigid"),
        ("P2", "0 0 0 0 0 0 0 0 0 0 0 0", "P2's left 3 x 3 block is singular"),
    ],
)
def test_singular_or_non_rigid_kitti_calibration_names_the_file(tmp_path, key, value, message):
    from fusionnet.config import shared_data_dir
    from fusionnet.data.readers.kitti import kitti_camera_and_extrinsics

    src = shared_data_dir() / "kitti_object_3frames/data/object/training/calib/000000.txt"
    if not src.is_file():
        pytest.skip("shared KITTI calibration not available")
    lines = [f"{key}: {value}" if ln.startswith(f"{key}:") else ln for ln in src.read_text().splitlines()]
    (tmp_path / "c.txt").write_text("\n".join(lines))
    with pytest.raises(ValueError, match=f"c.txt: {message}"):
        kitti_camera_and_extrinsics(read_kitti_calib(tmp_path / "c.txt"), 1242, 375, path=str(tmp_path / "c.txt"))


def test_per_frame_camera_errors_name_the_manifest(tmp_path):
    from fusionnet.data.sim.simulate import simulate_sequence

    seq = simulate_sequence(1, tmp_path / "s", frames=1, width=32, height=16)
    m = json.loads((seq / "manifest.json").read_text())
    m["frames"][0]["camera"] = {"model": "pinhole"}
    (seq / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ValueError, match=r"s/manifest.json: frames\[0\].camera"):
        Sequence(seq)
