"""Point Cloud Data (``.pcd``) reader: ASCII, binary and binary_compressed (LZF)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

_TYPES = {
    ("F", 4): "<f4",
    ("F", 8): "<f8",
    ("U", 1): "u1",
    ("U", 2): "<u2",
    ("U", 4): "<u4",
    ("U", 8): "<u8",
    ("I", 1): "i1",
    ("I", 2): "<i2",
    ("I", 4): "<i4",
    ("I", 8): "<i8",
}


def lzf_decompress(data: bytes, out_size: int) -> bytes:
    """Decode an LZF block (liblzf format) of known decompressed size."""
    src = memoryview(data)
    out = bytearray(out_size)
    i = o = 0
    n = len(src)
    while i < n:
        ctrl = src[i]
        i += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes
            ln = ctrl + 1
            if i + ln > n or o + ln > out_size:
                raise ValueError("corrupt LZF data (literal run overflows)")
            out[o : o + ln] = src[i : i + ln]
            i += ln
            o += ln
        else:  # back reference
            ln = ctrl >> 5
            ref = o - ((ctrl & 0x1F) << 8) - 1
            if ln == 7:
                if i >= n:
                    raise ValueError("corrupt LZF data (truncated length)")
                ln += src[i]
                i += 1
            if i >= n:
                raise ValueError("corrupt LZF data (truncated reference)")
            ref -= src[i]
            i += 1
            ln += 2
            if ref < 0 or o + ln > out_size:
                raise ValueError("corrupt LZF data (bad back reference)")
            for k in range(ln):  # may overlap: copy byte by byte
                out[o + k] = out[ref + k]
            o += ln
    if o != out_size:
        raise ValueError(f"corrupt LZF data: decoded {o} bytes, header says {out_size}")
    return bytes(out)


def _read_header(blob: bytes, path: Path) -> tuple[dict[str, list[str]], int]:
    """The header lines up to and including DATA, and the byte offset of the data section."""
    header: dict[str, list[str]] = {}
    pos = 0
    while True:
        end = blob.find(b"\n", pos)
        if end < 0:
            raise ValueError(f"{path}: PCD header has no DATA line")
        line = blob[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        if not vals:
            raise ValueError(f"{path}: PCD header line {key!r} has no value")
        header[key.upper()] = vals
        if key.upper() == "DATA":
            break
    for k in ("FIELDS", "SIZE", "TYPE", "POINTS", "DATA"):
        if not header.get(k):
            raise ValueError(f"{path}: PCD header lacks {k} (or its value)")
    return header, pos


class PCDCloud(dict):
    """The fields of a PCD file (name -> (N,) array, (N, C) for COUNT > 1) plus its layout.

    ``width`` x ``height`` is the organisation (``height == 1``: unorganised); ``organized(name)``
    reshapes a field to ``(height, width[, C])``; ``viewpoint`` is the 7 numbers of the header.
    Padding fields (``_``) are dropped.
    """

    width: int
    height: int
    viewpoint: tuple[float, ...]

    def organized(self, name: str) -> np.ndarray:
        v = self[name]
        return v.reshape(self.height, self.width, *v.shape[1:])


def _layout(header: dict[str, list[str]], path: Path) -> tuple[list, list[int], int, int, int]:
    """``(dtype spec, counts, points, width, height)`` from the header, all checked."""
    fields = header["FIELDS"]
    try:
        sizes = [int(s) for s in header["SIZE"]]
        counts = [int(c) for c in header.get("COUNT", ["1"] * len(fields))]
        n = int(header["POINTS"][0])
        width = int(header.get("WIDTH", [str(n)])[0])
        height = int(header.get("HEIGHT", ["1"])[0])
    except ValueError as e:
        raise ValueError(f"{path}: PCD header SIZE/COUNT/POINTS/WIDTH/HEIGHT is not an integer ({e})") from None
    types = header["TYPE"]
    if not (len(fields) == len(sizes) == len(types) == len(counts)):
        raise ValueError(f"{path}: PCD header FIELDS/SIZE/TYPE/COUNT lengths differ")
    if n < 0 or min(counts) < 1 or min(sizes) < 1 or width < 0 or height < 0:
        raise ValueError(f"{path}: PCD header has a negative POINTS/WIDTH/HEIGHT or a SIZE/COUNT below 1")
    if max(sizes) > 1 << 16 or max(counts) > 1 << 20:
        raise ValueError(f"{path}: PCD header SIZE {max(sizes)} / COUNT {max(counts)} is not a point field")
    if width * height != n:
        raise ValueError(f"{path}: PCD header says WIDTH {width} x HEIGHT {height} but POINTS {n}")
    dtypes = []
    for i, (f, s, t, c) in enumerate(zip(fields, sizes, types, counts, strict=True)):
        if f == "_":  # padding (PCL, pointcloud_to_pcd): raw bytes of any declared type, dropped
            dtypes.append((f"_pad{i}", f"V{s}", (c,)) if c > 1 else (f"_pad{i}", f"V{s}"))
            continue
        if (t.upper(), s) not in _TYPES:
            raise ValueError(f"{path}: unsupported PCD field type {t}{s} for {f!r}")
        if f in fields[:i]:
            raise ValueError(f"{path}: PCD field {f!r} appears twice")
        code = _TYPES[(t.upper(), s)]
        dtypes.append((f, code, (c,)) if c > 1 else (f, code))
    return dtypes, counts, n, width, height


def _read_ascii(body: bytes, n: int, dtypes: list, counts: list[int], path: Path) -> dict[str, np.ndarray]:
    rows = [r for r in body.decode("ascii", errors="replace").split("\n") if r.strip()]
    if len(rows) != n:
        raise ValueError(f"{path}: header says {n} points, ASCII data has {len(rows)} rows")
    width = sum(counts)
    cells = " ".join(rows).split()
    if len(cells) != n * width:
        raise ValueError(f"{path}: ASCII data has {len(cells)} values, expected {n} x {width}")
    out, col = {}, 0
    for (f, t, *_), c in zip(dtypes, counts, strict=True):
        if not f.startswith("_pad"):
            try:
                v = np.array(cells[col::width] if c == 1 else [cells[col + k :: width] for k in range(c)], np.float64)
            except ValueError as e:
                raise ValueError(f"{path}: ASCII data of field {f!r} is not numeric ({e})") from None
            if np.dtype(t).kind in "iu":
                _check_ascii_integers(v, np.dtype(t), f, path)
            out[f] = v.astype(t) if c == 1 else v.T.astype(t)
        col += c
    return out


def _check_ascii_integers(v: np.ndarray, dtype: np.dtype, field: str, path: Path) -> None:
    """Refuse ASCII values an integer field cannot hold (a cast would wrap them: ring 300 -> 44)."""
    info = np.iinfo(dtype)
    exact = 2.0**53  # beyond this float64 cannot tell neighbouring integers apart
    lo, hi = max(float(info.min), -exact), min(float(info.max), exact)
    bad = ~np.isfinite(v) | (v != np.round(v)) | (v < lo) | (v > hi)
    if bad.any():
        first = tuple(np.argwhere(bad)[0])  # (row,) or (component, row)
        raise ValueError(
            f"{path}: ASCII field {field!r} ({dtype}) cannot hold {v[first]:.10g} (data row {first[-1] + 1}; "
            f"{int(bad.sum())} values out of range [{info.min}, {info.max}] or not integers)"
        )


def _decompress(data: bytes, size: int) -> bytes:
    """LZF-decode with the C ``lzf`` module when installed (about 40x faster), else in Python."""
    try:
        import lzf
    except ImportError:
        return lzf_decompress(data, size)
    raw = lzf.decompress(data, size + 1) if size else b""  # +1: lzf returns None when the buffer is exactly full
    if raw is None or len(raw) != size:
        raise ValueError(f"corrupt LZF data: decoded {0 if raw is None else len(raw)} bytes, header says {size}")
    return raw


def _read_compressed(body: bytes, n: int, dt: np.dtype, dtypes: list, counts, path: Path) -> dict[str, np.ndarray]:
    if len(body) < 8:
        raise ValueError(f"{path}: binary_compressed data is truncated")
    csize, usize = (int(v) for v in np.frombuffer(body[:8], dtype="<u4"))  # Python ints: no uint32 wrap
    if usize != n * dt.itemsize:  # checked before decompressing: a lying header allocates nothing
        raise ValueError(f"{path}: header says {n} points ({n * dt.itemsize} bytes), compressed block holds {usize}")
    if len(body) < 8 + csize:
        raise ValueError(f"{path}: compressed block of {csize} bytes is truncated")
    if usize > 256 * max(csize, 1):  # LZF expands at most ~256x (a back reference of 264 bytes in 2)
        raise ValueError(f"{path}: {csize} compressed bytes cannot expand to {usize}")
    try:
        raw = _decompress(body[8 : 8 + csize], usize)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None
    out, off = {}, 0
    for (f, t, *_), c in zip(dtypes, counts, strict=True):  # column-major layout
        nbytes = n * np.dtype(t).itemsize * c
        if not f.startswith("_pad"):
            v = np.frombuffer(raw[off : off + nbytes], dtype=t)
            out[f] = (v.reshape(n, c) if c > 1 else v).copy()
        off += nbytes
    return out


def _looks_compressed(body: bytes, need: int) -> bool:
    """A ``binary_compressed`` body (two uint32 sizes, then exactly that many bytes) labelled ``binary``."""
    if len(body) < 8:
        return False
    csize, usize = (int(v) for v in np.frombuffer(body[:8], dtype="<u4"))
    return usize == need and need > 0 and len(body[8 + csize :].strip(b"\0\r\n ")) == 0 and 8 + csize <= len(body)


def _read_body(kind: str, body: bytes, n: int, dtypes: list, counts: list[int], path: Path) -> dict[str, np.ndarray]:
    dt = np.dtype(dtypes)
    if kind == "ascii":
        return _read_ascii(body, n, dtypes, counts, path)
    if kind == "binary":
        need = n * dt.itemsize
        if len(body) < need:
            raise ValueError(f"{path}: header says {n} points ({need} bytes), binary data has {len(body)} bytes")
        if _looks_compressed(body, need):
            raise ValueError(
                f"{path}: header says DATA binary but the data is a binary_compressed block "
                f"(sizes {need} bytes uncompressed in its first 8 bytes): fix the DATA line"
            )
        if len(body) - need >= max(dt.itemsize, 1) and body[need:].strip(b"\r\n "):  # NUL bytes are points too
            raise ValueError(
                f"{path}: header says {n} points ({need} bytes), binary data holds {len(body)} bytes "
                f"({(len(body) - need) // max(dt.itemsize, 1)} more points): the header is wrong"
            )
        arr = np.frombuffer(body[:need], dtype=dt)
        return {f: arr[f].copy() for f, *_ in dtypes if not f.startswith("_pad")}
    if kind == "binary_compressed":
        return _read_compressed(body, n, dt, dtypes, counts, path)
    raise ValueError(f"{path}: unknown PCD DATA kind {kind!r}")


def read_pcd(path: str | Path) -> PCDCloud:
    """Read a PCD (v0.5-0.7) file into a :class:`PCDCloud`: field name -> (N,) array (COUNT > 1
    gives (N, C)), with ``width``/``height`` (organised clouds) and ``viewpoint``.

    Padding fields named ``_`` (any number, any declared type) are skipped. A header that does
    not match the data (POINTS against WIDTH x HEIGHT, the byte count, the compressed sizes) is
    refused before anything is allocated.

    Raises:
        FileNotFoundError; ValueError naming the file when the header is malformed, a
        field type is unsupported, or the data section does not hold what the header says.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"PCD file not found: {path}")
    blob = path.read_bytes()
    header, pos = _read_header(blob, path)
    dtypes, counts, n, width, height = _layout(header, path)
    out = PCDCloud(_read_body(header["DATA"][0].lower(), blob[pos:], n, dtypes, counts, path))
    out.width, out.height = width, height
    try:
        out.viewpoint = tuple(float(v) for v in header.get("VIEWPOINT", "0 0 0 1 0 0 0".split()))
    except ValueError:
        raise ValueError(f"{path}: PCD VIEWPOINT is not numeric: {header['VIEWPOINT']}") from None
    return out


def write_pcd(path: str | Path, fields: dict[str, np.ndarray], data: str = "binary") -> None:
    """Write 1-D fields as a PCD v0.7 file (``ascii`` or ``binary``); used by tests and importers."""
    names = list(fields)
    cols = [np.asarray(fields[k]) for k in names]
    n = len(cols[0])
    inv = {v: k for k, v in _TYPES.items()}
    tcodes = [inv[np.dtype(c.dtype).newbyteorder("<").str if c.dtype.itemsize > 1 else c.dtype.str] for c in cols]
    head = [
        "# .PCD v0.7 - Point Cloud Data file format",
        "VERSION 0.7",
        "FIELDS " + " ".join(names),
        "SIZE " + " ".join(str(s) for _, s in tcodes),
        "TYPE " + " ".join(t for t, _ in tcodes),
        "COUNT " + " ".join("1" for _ in names),
        f"WIDTH {n}",
        "HEIGHT 1",
        "VIEWPOINT 0 0 0 1 0 0 0",
        f"POINTS {n}",
        f"DATA {data}",
    ]
    with open(path, "wb") as fh:
        fh.write(("\n".join(head) + "\n").encode())
        if data == "ascii":
            cells = [np.char.mod("%.9g", c) if c.dtype.kind == "f" else c.astype(str) for c in cols]
            fh.write(("\n".join(" ".join(row) for row in zip(*cells, strict=True)) + "\n").encode())
        elif data == "binary":
            dt = np.dtype([(k, c.dtype.newbyteorder("<")) for k, c in zip(names, cols, strict=True)])
            arr = np.empty(n, dtype=dt)
            for k, c in zip(names, cols, strict=True):
                arr[k] = c
            fh.write(arr.tobytes())
        else:
            raise ValueError(f"write_pcd supports ascii and binary, not {data!r}")
