"""PCD layouts real writers produce: padding fields, organised clouds, lying headers, both LZF decoders."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fusionnet.data.readers.pcd import lzf_decompress, read_pcd

HEAD = "VERSION 0.7\nFIELDS {f}\nSIZE {s}\nTYPE {t}\nCOUNT {c}\nWIDTH {w}\nHEIGHT {h}\nVIEWPOINT 0 0 0 1 0 0 0\n"


def _head(fields, sizes, types, counts, w, h=1, data="binary"):
    j = " ".join
    text = HEAD.format(f=j(fields), s=j(map(str, sizes)), t=j(types), c=j(map(str, counts)), w=w, h=h)
    return (text + f"POINTS {w * h}\nDATA {data}\n").encode()


def test_several_padding_fields_as_pcl_binary_writer_emits(tmp_path):
    # x y z _ intensity _ ring _: what PCL / pointcloud_to_pcd write for an Ouster / Velodyne dump
    n = 7
    dt = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("p0", "V4"), ("intensity", "<f4"),
                   ("p1", "V12"), ("ring", "<u2"), ("p2", "V2")])  # fmt: skip
    arr = np.zeros(n, dt)
    arr["x"], arr["y"], arr["z"] = np.arange(n), -np.arange(n), 2.0
    arr["intensity"], arr["ring"] = np.linspace(0, 1, n), np.arange(n) % 16
    head = _head(["x", "y", "z", "_", "intensity", "_", "ring", "_"], [4, 4, 4, 1, 4, 1, 2, 1],
                 ["F", "F", "F", "U", "F", "U", "U", "U"], [1, 1, 1, 4, 1, 12, 1, 2], n)  # fmt: skip
    (tmp_path / "pad.pcd").write_bytes(head + arr.tobytes())
    back = read_pcd(tmp_path / "pad.pcd")
    assert sorted(back) == ["intensity", "ring", "x", "y", "z"]
    for k in back:
        np.testing.assert_array_equal(back[k], arr[k])


def test_padding_with_a_nonstandard_type_in_ascii(tmp_path):
    # PCL's complex ascii fixture declares its padding with an odd TYPE; padding is skipped whatever it says
    head = _head(["x", "_", "y"], [4, 1, 4], ["F", "X", "F"], [1, 3, 1], 2, data="ascii")
    (tmp_path / "a.pcd").write_bytes(head + b"1.5 0 0 0 2.5\n-1 9 9 9 4\n")
    back = read_pcd(tmp_path / "a.pcd")
    np.testing.assert_array_equal(back["x"], np.float32([1.5, -1]))
    np.testing.assert_array_equal(back["y"], np.float32([2.5, 4]))
    assert "_" not in back


def test_organised_cloud_keeps_width_and_height(tmp_path):
    w, h = 5, 3
    x = np.arange(w * h, dtype=np.float32)
    (tmp_path / "o.pcd").write_bytes(_head(["x"], [4], ["F"], [1], w, h) + x.tobytes())
    back = read_pcd(tmp_path / "o.pcd")
    assert (back.width, back.height) == (w, h)
    np.testing.assert_array_equal(back.organized("x"), x.reshape(h, w))
    blob = (tmp_path / "o.pcd").read_bytes().replace(b"HEIGHT 3", b"HEIGHT 4")
    (tmp_path / "bad.pcd").write_bytes(blob)
    with pytest.raises(ValueError, match=r"bad.pcd: .*WIDTH 5 x HEIGHT 4 but POINTS 15"):
        read_pcd(tmp_path / "bad.pcd")


def test_header_with_fewer_points_than_the_data_is_refused(tmp_path):
    x = np.arange(10, dtype=np.float32)
    blob = _head(["x"], [4], ["F"], [1], 10) + x.tobytes()
    (tmp_path / "lie.pcd").write_bytes(blob.replace(b"WIDTH 10", b"WIDTH 6").replace(b"POINTS 10", b"POINTS 6"))
    with pytest.raises(ValueError, match=r"lie.pcd: .*4 more points"):
        read_pcd(tmp_path / "lie.pcd")
    asc = _head(["x"], [4], ["F"], [1], 2, data="ascii") + b"1\n2\n3\n"
    (tmp_path / "lie2.pcd").write_bytes(asc)
    with pytest.raises(ValueError, match=r"lie2.pcd: header says 2 points, ASCII data has 3 rows"):
        read_pcd(tmp_path / "lie2.pcd")
    # a trailing newline after binary data (some writers add one) is not a lie
    (tmp_path / "nl.pcd").write_bytes(_head(["x"], [4], ["F"], [1], 10) + x.tobytes() + b"\n\n\n\n\n")
    np.testing.assert_array_equal(read_pcd(tmp_path / "nl.pcd")["x"], x)
    # zero bytes after the declared points are points at the origin the header does not count
    one = _head(["x", "y", "z"], [4, 4, 4], ["F", "F", "F"], [1, 1, 1], 1) + np.ones(3, np.float32).tobytes()
    (tmp_path / "zeros.pcd").write_bytes(one + bytes(12000))
    with pytest.raises(ValueError, match=r"zeros.pcd: header says 1 points .*1000 more points"):
        read_pcd(tmp_path / "zeros.pcd")


lzf = pytest.importorskip("lzf")


@settings(max_examples=1000, deadline=None)
@given(st.binary(min_size=1, max_size=600), st.integers(1, 6))
def test_python_lzf_decoder_equals_the_c_module(data, repeat):
    raw = data * repeat  # repetition gives back references
    comp = lzf.compress(raw)
    if comp is None:  # incompressible input: lzf refuses to grow it
        return
    assert lzf_decompress(comp, len(raw)) == raw
    assert lzf.decompress(comp, len(raw)) == raw


def test_compressed_file_reads_the_same_with_either_decoder(tmp_path, monkeypatch):
    import builtins

    n = 300
    x = np.repeat(np.arange(30, dtype=np.float32), 10)
    ring = (np.arange(n) % 16).astype(np.uint16)
    raw = x.tobytes() + ring.tobytes()
    comp = lzf.compress(raw)
    head = _head(["x", "ring"], [4, 2], ["F", "U"], [1, 1], n, data="binary_compressed")
    (tmp_path / "c.pcd").write_bytes(head + np.array([len(comp), len(raw)], "<u4").tobytes() + comp)
    fast = read_pcd(tmp_path / "c.pcd")
    real_import = builtins.__import__

    def no_lzf(name, *a, **k):
        if name == "lzf":
            raise ImportError("no lzf")
        return real_import(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_lzf)
    slow = read_pcd(tmp_path / "c.pcd")
    for k in ("x", "ring"):
        np.testing.assert_array_equal(fast[k], slow[k])
    np.testing.assert_array_equal(fast["x"], x)
