"""Bounded reads: what a file declares (the shapes in an ``.npz``'s member headers, the size in an
image's header) is checked against a budget before anything is allocated, so a small file cannot
make a reader take gigabytes.

The limits live here, in one place, and can be raised per process:

* ``FUSIONNET_MAX_POINTS`` (default 2,000,000, several sweeps of a 128-beam LiDAR): points in one
  cloud; a cloud's arrays may hold up to 8 eight-byte values per point (128 MB).
* ``FUSIONNET_MAX_PIXELS`` (default 25,000,000, a 5000 x 5000 camera): pixels of one image; the
  arrays of an image-sized file (ground truth, a cached depth map) may hold 4 eight-byte values per
  pixel of the camera they belong to.
"""

from __future__ import annotations

import os
import struct
import zipfile
from pathlib import Path

import numpy as np

DEFAULT_MAX_POINTS = 2_000_000
DEFAULT_MAX_PIXELS = 25_000_000
VALUES_PER_POINT = 8
VALUES_PER_PIXEL = 4


def _limit(name: str, default: int) -> int:
    raw = os.environ.get(name)
    if raw is None:
        return default
    try:
        value = int(raw)
    except ValueError:
        raise ValueError(f"{name}={raw!r} is not an integer") from None
    if value < 1:
        raise ValueError(f"{name} must be >= 1, got {value}")
    return value


def max_points() -> int:
    """Points allowed in one cloud (``FUSIONNET_MAX_POINTS``)."""
    return _limit("FUSIONNET_MAX_POINTS", DEFAULT_MAX_POINTS)


def max_pixels() -> int:
    """Pixels allowed in one image (``FUSIONNET_MAX_PIXELS``)."""
    return _limit("FUSIONNET_MAX_PIXELS", DEFAULT_MAX_PIXELS)


def cloud_bytes() -> int:
    """Bytes the arrays of one cloud file may take uncompressed (8-byte values)."""
    return max_points() * VALUES_PER_POINT * 8


def image_bytes(pixels: int | None = None) -> int:
    """Bytes the arrays of one image-sized file may take (``pixels`` of a known camera, else the limit)."""
    return min(max_pixels(), pixels or max_pixels()) * VALUES_PER_PIXEL * 8


def npz_headers(path: str | Path) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """``name -> (shape, dtype)`` of every array in an ``.npz``, from the zip directory and each
    member's ``.npy`` header only (nothing is decompressed past the header).

    Raises:
        FileNotFoundError; ValueError naming the file: not a zip, a member that is not an
        ``.npy``, an object (pickled) dtype, or a header declaring more bytes than the member holds.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"missing file: {path}")
    out = {}
    try:
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                if not info.filename.endswith(".npy"):
                    raise ValueError(f"member {info.filename!r} is not an .npy array")
                with zf.open(info) as fp:
                    version = np.lib.format.read_magic(fp)
                    read = (
                        np.lib.format.read_array_header_1_0
                        if version == (1, 0)
                        else np.lib.format.read_array_header_2_0
                    )
                    shape, _, dtype = read(fp, max_header_size=10_000)
                if dtype.hasobject:
                    raise ValueError(f"member {info.filename!r} holds Python objects (dtype {dtype})")
                nbytes = int(np.prod(shape, dtype=object)) * dtype.itemsize
                if nbytes > info.file_size:
                    raise ValueError(f"member {info.filename!r} declares {nbytes} bytes but holds {info.file_size}")
                out[info.filename[:-4]] = (tuple(int(s) for s in shape), dtype)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None
    except Exception as e:  # noqa: BLE001 - zipfile / zlib / numpy raise many kinds on damaged bytes
        raise ValueError(f"{path}: corrupt or not an .npz file ({type(e).__name__}: {e})") from None
    return out


def load_npz(path: str | Path, max_bytes: int, keys: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` (only ``keys`` when given; others are never decompressed), after
    :func:`npz_headers` has shown they fit in ``max_bytes`` together.

    Raises:
        FileNotFoundError; ValueError naming the file and the budget's environment variable.
    """
    path = Path(path)
    heads = npz_headers(path)
    names = [k for k in heads if keys is None or k in keys]
    total = sum(int(np.prod(heads[k][0], dtype=object)) * heads[k][1].itemsize for k in names)
    if total > max_bytes:
        raise ValueError(
            f"{path}: arrays {names} declare {total / 1e6:.1f} MB, more than this reader allows "
            f"({max_bytes / 1e6:.1f} MB; raise FUSIONNET_MAX_POINTS / FUSIONNET_MAX_PIXELS for larger data)"
        )
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in names}
    except Exception as e:  # noqa: BLE001 - damaged compressed data past the headers
        raise ValueError(f"{path}: corrupt or not an .npz file ({type(e).__name__}: {e})") from None


def image_size(data: bytes) -> tuple[int, int] | None:
    """``(width, height)`` from a PNG, JPEG, BMP or PNM header; None for other formats (and a JPEG
    whose frame header lies past ``data``).

    Raises:
        ValueError: a PNG / JPEG / BMP whose header is truncated.
    """
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        if len(data) < 24 or data[12:16] != b"IHDR":
            raise ValueError("truncated PNG header")
        return struct.unpack(">II", data[16:24])
    if data[:2] == b"BM":
        if len(data) < 26:
            raise ValueError("truncated BMP header")
        w, h = struct.unpack("<ii", data[18:26])
        return abs(w), abs(h)
    if data[:2] == b"\xff\xd8":
        return _jpeg_size(data)
    if data[:1] == b"P" and data[1:2] in b"123456":
        fields = data[2:64].split()
        if len(fields) >= 2 and fields[0].isdigit() and fields[1].isdigit():
            return int(fields[0]), int(fields[1])
    return None


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    pos = 2
    while pos + 4 <= len(data):
        if data[pos] != 0xFF:
            return None  # not at a marker: a damaged stream, left to the decoder (no byte-by-byte scan)
        marker = data[pos + 1]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7 or marker == 0xFF:
            pos += 1 if marker == 0xFF else 2
            continue
        (length,) = struct.unpack(">H", data[pos + 2 : pos + 4])
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            if pos + 9 > len(data):
                break
            h, w = struct.unpack(">HH", data[pos + 5 : pos + 9])
            return w, h
        pos += 2 + length
    return None  # no frame header in the bytes given: left to the decoder


def check_image_bytes(data: bytes, where: str | Path) -> None:
    """Refuse an encoded image whose header declares more than ``FUSIONNET_MAX_PIXELS`` pixels,
    before it is decoded."""
    try:
        size = image_size(data)
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None
    if size is not None and size[0] * size[1] > max_pixels():
        raise ValueError(
            f"{where}: image header declares {size[0]} x {size[1]} pixels, more than FUSIONNET_MAX_PIXELS "
            f"({max_pixels()})"
        )
