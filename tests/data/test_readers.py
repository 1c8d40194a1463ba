import json

import numpy as np
import pytest

from fusionnet.data.readers.nuscenes import read_nuscenes_sample
from fusionnet.data.readers.pcd import lzf_decompress, read_pcd, write_pcd
from fusionnet.data.readers.vlp16_sample import read_vlp16_sample
from fusionnet.geometry import project_points
from tests.conftest import NUSC_ROOT, VLP16_ROOT, need


def test_vlp16_sample_counts_and_projection():
    root = need(VLP16_ROOT)
    f = read_vlp16_sample(root)
    assert f.points.shape == (21903, 3) and f.ring.max() == 15 and f.image.shape == (720, 1280, 3)
    first = (root / "1621940222454757.pcd").read_text().splitlines()[11].split()
    assert f.points[0].tolist() == pytest.approx([float(v) for v in first[:3]])
    # independent recipe from the calibration notes: Mc @ [Rlc Tlc] @ (-y, -z, x, 1), keep x > 0
    mc = np.array([893.509583, 0, 632.748104, 0, 0, 910.772888, 393.341688, 0, 0, 0, 1, 0]).reshape(3, 4)
    rt = np.eye(4)
    rt[:3, :3] = np.array(
        [0.999478, 0.0301283, 0.0116781, -0.0240397, 0.9348230, -0.3542980, -0.0215914, 0.3538320, 0.9350600]
    ).reshape(3, 3)
    rt[:3, 3] = [0.0103788, -0.00362065, -0.0790913]
    p = f.points.double().numpy()
    q = np.c_[-p[:, 1], -p[:, 2], p[:, 0], np.ones(len(p))]
    h = (mc @ rt @ q.T).T
    uv = h[:, :2] / h[:, 2:]
    inside = (p[:, 0] > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < 1280) & (uv[:, 1] >= 0) & (uv[:, 1] < 720)
    assert inside.sum() == pytest.approx(2997, abs=15)
    pr = project_points(f.points.double(), f.camera, f.extrinsics)
    both = pr.valid.numpy() & inside
    assert both.sum() > 2950
    np.testing.assert_allclose(pr.uv.numpy()[both], uv[both], atol=1e-6)


def test_nuscenes_projection_matches_json_recipe():
    root = need(NUSC_ROOT)
    f = read_nuscenes_sample(root, "CAM_FRONT")
    info = json.loads((root / "derived" / "calib_and_boxes.json").read_text())
    cam = info["images"]["CAM_FRONT"]
    raw = np.fromfile(
        root / "demo" / "data" / "nuscenes" / info["lidar_points"]["lidar_path"], dtype=np.float32
    ).reshape(-1, 5)
    c = (np.asarray(cam["lidar2cam"]) @ np.c_[raw[:, :3], np.ones(len(raw))].T).T
    uv = (np.asarray(cam["cam2img"]) @ c[:, :3].T).T
    uv = uv[:, :2] / uv[:, 2:]
    inside = (c[:, 2] > 1e-3) & (uv[:, 0] >= -0.5) & (uv[:, 0] < 1599.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] < 899.5)
    assert inside.sum() == pytest.approx(3067, abs=10)
    pr = project_points(f.points.double(), f.camera, f.extrinsics)
    assert (pr.valid.numpy() == inside).all()
    np.testing.assert_allclose(pr.uv.numpy()[inside], uv[inside], atol=1e-5)
    assert f.ring.max() == 31
    with pytest.raises(ValueError, match="no camera"):
        read_nuscenes_sample(root, "CAM_TOP")


@pytest.mark.parametrize("kind", ["ascii", "binary"])
def test_pcd_round_trip(tmp_path, kind):
    rng = np.random.default_rng(0)
    fields = {
        "x": rng.normal(size=50).astype(np.float32),
        "y": rng.normal(size=50).astype(np.float32),
        "ring": rng.integers(0, 16, 50).astype(np.uint16),
    }
    write_pcd(tmp_path / "a.pcd", fields, kind)
    back = read_pcd(tmp_path / "a.pcd")
    for k, v in fields.items():
        np.testing.assert_array_equal(back[k], v)


def _lzf_literal_encode(data: bytes) -> bytes:
    """A valid (uncompressed) LZF stream: literal runs of at most 32 bytes."""
    out = bytearray()
    for i in range(0, len(data), 32):
        chunk = data[i : i + 32]
        out.append(len(chunk) - 1)
        out += chunk
    return bytes(out)


def test_lzf_back_references():
    # "abcabcabc": literal 'abc', then a back reference of length 6 at distance 3
    stream = bytes([2]) + b"abc" + bytes([(4 << 5) | 0, 2])
    assert lzf_decompress(stream, 9) == b"abcabcabc"
    with pytest.raises(ValueError, match="corrupt"):
        lzf_decompress(stream, 12)


def test_pcd_binary_compressed(tmp_path):
    x = np.arange(20, dtype=np.float32)
    ring = (np.arange(20) % 16).astype(np.uint16)
    raw = x.tobytes() + ring.tobytes()  # column-major, as PCL writes it
    comp = _lzf_literal_encode(raw)
    head = (
        b"VERSION 0.7\nFIELDS x ring\nSIZE 4 2\nTYPE F U\nCOUNT 1 1\nWIDTH 20\nHEIGHT 1\n"
        b"POINTS 20\nDATA binary_compressed\n"
    )
    (tmp_path / "c.pcd").write_bytes(head + np.array([len(comp), len(raw)], dtype="<u4").tobytes() + comp)
    back = read_pcd(tmp_path / "c.pcd")
    np.testing.assert_array_equal(back["x"], x)
    np.testing.assert_array_equal(back["ring"], ring)


def test_pcd_lying_header(tmp_path):
    write_pcd(tmp_path / "a.pcd", {"x": np.zeros(10, np.float32)}, "binary")
    blob = (tmp_path / "a.pcd").read_bytes().replace(b"POINTS 10", b"POINTS 99").replace(b"WIDTH 10", b"WIDTH 99")
    (tmp_path / "b.pcd").write_bytes(blob)
    with pytest.raises(ValueError, match="header says 99 points"):
        read_pcd(tmp_path / "b.pcd")
    (tmp_path / "c.pcd").write_bytes(b"VERSION 0.7\nFIELDS x\n")
    with pytest.raises(ValueError, match="no DATA"):
        read_pcd(tmp_path / "c.pcd")


def test_pcd_lying_sizes_are_refused_before_allocating(tmp_path):
    import struct
    import time

    from fusionnet.data.readers.pcd import read_pcd

    head = b"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1000\nHEIGHT 1\nPOINTS 1000\n"
    cases = {
        "huge.pcd": head + b"DATA binary_compressed\n" + struct.pack("<II", 10, 0xFFFFFFF0) + b"\0" * 10,
        "wrap.pcd": head + b"DATA binary_compressed\n" + struct.pack("<II", 0xFFFFFFFC, 12000) + b"\0" * 10,
        "nopoints.pcd": head.replace(b"POINTS 1000", b"POINTS") + b"DATA ascii\n1 2 3\n",
    }
    for name, blob in cases.items():
        (tmp_path / name).write_bytes(blob)
        t0 = time.perf_counter()
        with pytest.raises(ValueError, match=name):
            read_pcd(tmp_path / name)
        assert time.perf_counter() - t0 < 1.0, name


def test_hostile_sequences_and_geometry_are_clear_errors(tmp_path):
    import torch

    from fusionnet.data.sequence import Sequence
    from fusionnet.data.sim.simulate import simulate_sequence
    from fusionnet.geometry import Extrinsics, estimate_rings

    mirror = torch.eye(4, dtype=torch.float64)
    mirror[1, 1] = -1.0
    with pytest.raises(ValueError, match="reflection"):
        Extrinsics(mirror)
    pts = torch.randn(100, 3)
    pts[7, 0] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        estimate_rings(pts, 16)
    out = simulate_sequence(4, tmp_path / "s", frames=1, width=64, height=32)
    gt = sorted((out / "gt").glob("*.npz"))[0]
    with np.load(gt) as z:
        arrays = {k: z[k] for k in z.files}
    np.savez(gt, **{**arrays, "range": np.zeros((10, 10), np.float32)})
    with pytest.raises(ValueError, match="ground truth 'range'"):
        Sequence(out).load(0)
    gt.write_bytes(gt.read_bytes()[:100])  # what a killed writer leaves
    with pytest.raises(ValueError, match=f"{gt.name}: corrupt"):
        Sequence(out).load(0)
    m = json.loads((out / "manifest.json").read_text())
    for bad, needle in (
        ({**m, "frames": {"0": 1}}, "must be a list"),
        ({**m, "frames": [{**m["frames"][0], "pose": 3}]}, "4x4"),
    ):
        (out / "manifest.json").write_text(json.dumps(bad))
        with pytest.raises(ValueError, match=needle):
            Sequence(out)


def test_a_calibration_text_with_nan_is_refused_naming_the_file_and_key(tmp_path):
    from fusionnet.data.readers.vlp16_sample import read_matrix_text

    p = tmp_path / "calib.txt"
    p.write_text("Mc: 1 0 0 0 0 1 0 0 0 0 1 0\nRlc: 1 0 0 0 1 0 0 0 nan\nTlc: 0 0 0\n")
    with pytest.raises(ValueError, match=r"calib.txt: calibration key 'Rlc' holds a non-finite value"):
        read_matrix_text(p, {"Mc": 12, "Rlc": 9, "Tlc": 3})
    p.write_text("Mc: 1 0 0 0 0 1 0 0 0 0 1 0\nRlc: 1 0 0 0 1 0 0 0 1\nTlc: 0 inf 0\n")
    with pytest.raises(ValueError, match="'Tlc' holds a non-finite"):
        read_matrix_text(p, {"Mc": 12, "Rlc": 9, "Tlc": 3})


def test_point_fields_of_different_lengths_name_the_cloud():
    from fusionnet.data.readers.cloud import cloud_from_fields

    f = {"x": np.zeros(5, np.float32), "y": np.zeros(5, np.float32), "z": np.zeros(4, np.float32)}
    with pytest.raises(ValueError, match=r"scan7.pcd: the point fields differ in length"):
        cloud_from_fields(f, "scan7.pcd")
    f["z"] = np.zeros(5, np.float32)
    f["ring"] = np.zeros(3, np.uint16)
    with pytest.raises(ValueError, match="scan7.pcd"):
        cloud_from_fields(f, "scan7.pcd")
    f["ring"] = np.zeros(5, np.uint16)
    pts, ring, _ = cloud_from_fields(f, "scan7.pcd")
    assert pts.shape == (5, 3) and ring.shape == (5,)
