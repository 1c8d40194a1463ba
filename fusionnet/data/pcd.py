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
        header[key.upper()] = vals
        if key.upper() == "DATA":
            break
    for k in ("FIELDS", "SIZE", "TYPE", "POINTS", "DATA"):
        if not header.get(k):
            raise ValueError(f"{path}: PCD header lacks {k} (or its value)")
    return header, pos


def _read_ascii(body: bytes, n: int, dtypes: list, counts: list[int], path: Path) -> dict[str, np.ndarray]:
    rows = [r for r in body.decode("ascii", errors="replace").split("\n") if r.strip()]
    if len(rows) < n:
        raise ValueError(f"{path}: header says {n} points, ASCII data has {len(rows)} rows")
    try:
        vals = np.array(" ".join(rows[:n]).split(), dtype=np.float64)
    except ValueError as e:
        raise ValueError(f"{path}: ASCII data is not numeric ({e})") from None
    width = sum(counts)
    if vals.size != n * width:
        raise ValueError(f"{path}: ASCII data has {vals.size} values, expected {n} x {width}")
    vals = vals.reshape(n, width)
    out, col = {}, 0
    for (f, t, *_), c in zip(dtypes, counts, strict=True):
        v = vals[:, col : col + c].astype(t)
        out[f] = v[:, 0] if c == 1 else v
        col += c
    return out


def _read_compressed(body: bytes, n: int, dt: np.dtype, dtypes: list, counts, path: Path) -> dict[str, np.ndarray]:
    if len(body) < 8:
        raise ValueError(f"{path}: binary_compressed data is truncated")
    csize, usize = (int(v) for v in np.frombuffer(body[:8], dtype="<u4"))  # Python ints: no uint32 wrap
    if usize != n * dt.itemsize:  # checked before decompressing: a lying header allocates nothing
        raise ValueError(f"{path}: header says {n} points ({n * dt.itemsize} bytes), compressed block holds {usize}")
    if len(body) < 8 + csize:
        raise ValueError(f"{path}: compressed block of {csize} bytes is truncated")
    raw = lzf_decompress(body[8 : 8 + csize], usize)
    out, off = {}, 0
    for (f, t, *_), c in zip(dtypes, counts, strict=True):  # column-major layout
        nbytes = n * np.dtype(t).itemsize * c
        v = np.frombuffer(raw[off : off + nbytes], dtype=t)
        out[f] = (v.reshape(n, c) if c > 1 else v).copy()
        off += nbytes
    return out


def read_pcd(path: str | Path) -> dict[str, np.ndarray]:
    """Read a PCD v0.7 file into a dict of field name -> (N,) array (COUNT > 1 gives (N, C)).

    Raises:
        FileNotFoundError; ValueError naming the file when the header is malformed, a
        field type is unsupported, or the data section is shorter than the header says.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"PCD file not found: {path}")
    blob = path.read_bytes()
    header, pos = _read_header(blob, path)
    fields = header["FIELDS"]
    try:
        sizes = [int(s) for s in header["SIZE"]]
        counts = [int(c) for c in header.get("COUNT", ["1"] * len(fields))]
        n = int(header["POINTS"][0])
    except ValueError as e:
        raise ValueError(f"{path}: PCD header SIZE/COUNT/POINTS is not an integer ({e})") from None
    types = header["TYPE"]
    if not (len(fields) == len(sizes) == len(types) == len(counts)):
        raise ValueError(f"{path}: PCD header FIELDS/SIZE/TYPE/COUNT lengths differ")
    if n < 0 or min(counts) < 1:
        raise ValueError(f"{path}: PCD header has a negative POINTS or a COUNT below 1")
    kind = header["DATA"][0].lower()
    dtypes = []
    for f, s, t, c in zip(fields, sizes, types, counts, strict=True):
        if (t, s) not in _TYPES:
            raise ValueError(f"{path}: unsupported PCD field type {t}{s} for {f!r}")
        dtypes.append((f, _TYPES[(t, s)], (c,)) if c > 1 else (f, _TYPES[(t, s)]))
    dt = np.dtype(dtypes)
    body = blob[pos:]
    if kind == "ascii":
        return _read_ascii(body, n, dtypes, counts, path)
    if kind == "binary":
        need = n * dt.itemsize
        if len(body) < need:
            raise ValueError(f"{path}: header says {n} points ({need} bytes), binary data has {len(body)} bytes")
        arr = np.frombuffer(body[:need], dtype=dt)
        return {f: arr[f].copy() for f in fields}
    if kind == "binary_compressed":
        return _read_compressed(body, n, dt, dtypes, counts, path)
    raise ValueError(f"{path}: unknown PCD DATA kind {kind!r}")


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
