"""The one atomic writer of the package (text and npz): a reader sees the old file or the new one,
a failed write leaves neither a part nor a temporary, and a killed writer's temporary is one that
``remove_stale`` recognises."""

import os

import numpy as np
import pytest

from fusionnet.data.partials import STALE, remove_stale, temporary_for, write_npz_atomic, write_text_atomic


def test_text_and_npz_round_trip(tmp_path):
    p = write_text_atomic(tmp_path / "sub" / "a.json", '{"x": 1}')
    assert p.read_text() == '{"x": 1}'
    for compressed in (False, True):
        q = write_npz_atomic(tmp_path / f"b{compressed}.npz", compressed=compressed, depth=np.arange(6.0).reshape(2, 3))
        with np.load(q) as z:
            assert np.array_equal(z["depth"], np.arange(6.0).reshape(2, 3))
    assert sorted(x.name for x in tmp_path.iterdir()) == ["bFalse.npz", "bTrue.npz", "sub"]  # no temporaries


def test_a_failed_write_keeps_the_old_file_and_no_temporary(tmp_path):
    p = write_text_atomic(tmp_path / "a.txt", "old")
    with pytest.raises(TypeError):
        write_text_atomic(p, 123)  # type: ignore[arg-type]

    class Boom:
        def __array__(self, *a, **k):
            raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        write_npz_atomic(tmp_path / "a.npz", x=Boom())
    assert p.read_text() == "old" and sorted(x.name for x in tmp_path.iterdir()) == ["a.txt"]


def test_a_dead_writers_temporary_is_removed_a_live_ones_kept(tmp_path):
    mine = temporary_for(tmp_path / "frame.npz")
    assert mine.name == f".frame.partial-{os.getpid()}.npz" and STALE.match(mine.name)
    dead = tmp_path / ".frame.partial-999999999.npz"  # no such process
    dead.write_bytes(b"x")
    mine.write_bytes(b"x")
    assert remove_stale(tmp_path) == [dead] and mine.exists()


def test_a_full_disk_names_the_file(tmp_path, monkeypatch):
    import errno

    def full(fh, **arrays):  # what numpy's zip writer raises on a full disk: an OSError without a file
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savez", full)
    with pytest.raises(OSError) as e:
        write_npz_atomic(tmp_path / "frame.npz", depth=np.zeros(3))
    assert e.value.errno == errno.ENOSPC and e.value.filename == str(tmp_path / "frame.npz")
    assert list(tmp_path.iterdir()) == []


def test_a_sequence_writer_on_a_full_disk_names_the_file(tmp_path, monkeypatch):
    import errno

    from fusionnet.data import sequence

    def full(path, **arrays):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(sequence.np, "savez_compressed", full)
    with pytest.raises(OSError) as e:
        sequence.save_npz(tmp_path / "lidar" / "000000.npz", {"points": np.zeros((2, 3))})
    assert e.value.errno == errno.ENOSPC and e.value.filename.endswith("lidar/000000.npz")


def test_a_damaged_png_is_one_error_naming_the_file_and_prints_nothing(tmp_path, capfd):
    import cv2

    from fusionnet.data.frame import read_image_rgb

    ok, png = cv2.imencode(".png", np.zeros((50, 50, 3), np.uint8))
    bad = bytearray(png.tobytes())
    bad[60:80] = b"x" * 20  # the image data's checksum no longer matches
    p = tmp_path / "cam.png"
    p.write_bytes(bytes(bad))
    with pytest.raises(ValueError, match=r"cam.png: image does not decode \(corrupt or not an image: libpng error"):
        read_image_rgb(p)
    out, err = capfd.readouterr()
    assert "libpng" not in err and "libpng" not in out
