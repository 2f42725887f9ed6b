"""PCL's PCD format, v0.7: read ascii, binary and binary_compressed; write ascii and binary.

Files written here open in PCL's tools (pcl_viewer, pcl_voxel_grid) and in Open3D. Colours use
PCL's packed `rgb` field: a float32 whose bits are 0x00RRGGBB.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from jaxzms.io.atomic import atomic_open

_TYPES = {
    ("F", 4): np.float32,
    ("F", 8): np.float64,
    ("U", 1): np.uint8,
    ("U", 2): np.uint16,
    ("U", 4): np.uint32,
    ("U", 8): np.uint64,
    ("I", 1): np.int8,
    ("I", 2): np.int16,
    ("I", 4): np.int32,
    ("I", 8): np.int64,
}
_HEADER_KEYS = (
    "VERSION",
    "FIELDS",
    "SIZE",
    "TYPE",
    "COUNT",
    "WIDTH",
    "HEIGHT",
    "VIEWPOINT",
    "POINTS",
    "DATA",
)


class PcdError(ValueError):
    """A malformed PCD file; the message names the file and the offending header line."""


def lzf_decompress(data: bytes, expected_size: int) -> bytes:
    """Decompress an LZF stream (liblzf format, as PCL's binary_compressed uses): by liblzf
    itself where `python-neo-lzf` is installed (`pip install 'jaxzms[fast]'`, hundreds of MB/s),
    else in pure Python (a few MB/s)."""
    try:
        import lzf
    except ImportError:
        return lzf_decompress_python(data, expected_size)
    try:
        out = lzf.decompress(bytes(data), expected_size)
    except ValueError as err:  # liblzf's own check: corrupt data or more than expected_size
        raise ValueError(f"LZF data is corrupt or longer than the header's {expected_size} bytes ({err})") \
            from None
    if out is None or len(out) != expected_size:
        got = 0 if out is None else len(out)
        raise ValueError(f"LZF data gave {got} bytes, header says {expected_size}")
    return out


def lzf_decompress_python(data: bytes, expected_size: int) -> bytes:
    """`lzf_decompress` in pure Python (the fallback without python-neo-lzf)."""
    out = bytearray(expected_size)
    i = o = 0
    n = len(data)
    while i < n:
        ctrl = data[i]
        i += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes
            length = ctrl + 1
            if i + length > n or o + length > expected_size:
                raise ValueError("LZF literal run past the end of the data")
            out[o : o + length] = data[i : i + length]
            i += length
            o += length
        else:  # back reference
            length = ctrl >> 5
            if length == 7:
                length += data[i]
                i += 1
            ref = o - ((ctrl & 0x1F) << 8) - data[i] - 1
            i += 1
            length += 2
            if ref < 0 or o + length > expected_size:
                raise ValueError("LZF back reference out of range")
            for _ in range(length):  # may overlap itself: copy byte by byte
                out[o] = out[ref]
                o += 1
                ref += 1
    if o != expected_size:
        raise ValueError(f"LZF data gave {o} bytes, header says {expected_size}")
    return bytes(out)


def _parse_header(path: Path, raw: bytes) -> tuple[dict, int]:
    """Header fields and the byte offset of the data."""
    header: dict = {}
    pos = 0
    lineno = 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            raise PcdError(f"{path}: header ends before a DATA line (line {lineno + 1})")
        line = raw[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        lineno += 1
        if not line or line.startswith("#"):
            continue
        key, *values = line.split()
        if key not in _HEADER_KEYS:
            raise PcdError(f"{path}: line {lineno}: unknown header key {key!r} in {line!r}")
        header[key] = (values, lineno, line)
        if key == "DATA":
            return header, pos


def _fields(path: Path, header: dict):
    def need(key):
        if key not in header:
            raise PcdError(f"{path}: header has no {key} line")
        return header[key]

    names, *_ = need("FIELDS")
    sizes, sl, sline = need("SIZE")
    types, tl, tline = need("TYPE")
    counts, cl, cline = header.get("COUNT", (["1"] * len(names), 0, ""))
    for vals, ln, line, what in (
        (sizes, sl, sline, "SIZE"),
        (types, tl, tline, "TYPE"),
        (counts, cl, cline, "COUNT"),
    ):
        if len(vals) != len(names):
            raise PcdError(
                f"{path}: line {ln}: {what} has {len(vals)} entries, FIELDS has {len(names)}: {line!r}"
            )
    dtype = []
    for name, size, typ, count in zip(names, sizes, types, counts):
        try:
            np_type = _TYPES[(typ, int(size))]
            count = int(count)
        except (KeyError, ValueError):
            raise PcdError(
                f"{path}: line {tl}: unsupported TYPE/SIZE {typ}/{size} for field {name!r}: {tline!r}"
            ) from None
        dtype.append((name, np_type, count))
    return dtype


def _int_field(path, header, key, default=None):
    if key not in header:
        if default is not None:
            return default
        raise PcdError(f"{path}: header has no {key} line")
    values, ln, line = header[key]
    try:
        (value,) = values
        value = int(value)
        if value < 0:
            raise ValueError
        return value
    except ValueError:
        raise PcdError(f"{path}: line {ln}: {key} must be one non-negative integer: {line!r}") from None


def read_pcd_fields(path) -> dict[str, np.ndarray]:
    """All fields of a PCD file, as {name: (N,) or (N, count) array}; padding fields ("_") dropped."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such PCD file: {path}")
    raw = path.read_bytes()
    header, offset = _parse_header(path, raw)
    fields = _fields(path, header)
    width = _int_field(path, header, "WIDTH")
    height = _int_field(path, header, "HEIGHT", default=1)
    points = _int_field(path, header, "POINTS", default=width * height)
    if points != width * height:
        ln = header["POINTS"][1]
        raise PcdError(f"{path}: line {ln}: POINTS {points} != WIDTH * HEIGHT = {width * height}")
    values, ln, line = header["DATA"]
    kind = values[0] if values else ""
    # Unique names so that repeated "_" padding fields make a valid structured dtype.
    names = [f"_pad{i}" if name == "_" else name for i, (name, _, _) in enumerate(fields)]
    dtype = np.dtype([(nm, t, (c,)) if c > 1 else (nm, t) for nm, (_, t, c) in zip(names, fields)])
    body = raw[offset:]
    if kind == "ascii":
        text = body.decode("ascii", errors="replace").split()
        flat_count = sum(c for _, _, c in fields)
        if len(text) < points * flat_count:
            raise PcdError(f"{path}: ascii data has {len(text)} values, header needs {points * flat_count}")
        table = np.array(text[: points * flat_count], dtype=np.float64).reshape(points, flat_count)
        out, col = {}, 0
        for nm, (_, t, c) in zip(names, fields):
            block = table[:, col : col + c]
            col += c
            if np.dtype(t).kind in "ui":
                block = block.astype(np.int64)
            out[nm] = block.astype(t).reshape(points) if c == 1 else block.astype(t)
    elif kind == "binary":
        need = points * dtype.itemsize
        if len(body) < need:
            raise PcdError(f"{path}: binary data has {len(body)} bytes, header needs {need}")
        arr = np.frombuffer(body, dtype=dtype, count=points)
        out = {nm: np.array(arr[nm]) for nm in names}
    elif kind == "binary_compressed":
        if len(body) < 8:
            raise PcdError(f"{path}: binary_compressed data is missing its size words")
        csize, usize = struct.unpack("<II", body[:8])
        if usize != points * dtype.itemsize:
            raise PcdError(
                f"{path}: binary_compressed size {usize} != {points} points x {dtype.itemsize} bytes"
            )
        try:
            data = lzf_decompress(body[8 : 8 + csize], usize) if usize else b""
        except ValueError as err:
            raise PcdError(f"{path}: corrupt binary_compressed data: {err}") from None
        out, pos = {}, 0
        for nm, (_, t, c) in zip(names, fields):  # structure of arrays: field after field
            nbytes = points * np.dtype(t).itemsize * c
            block = np.frombuffer(data[pos : pos + nbytes], dtype=t)
            pos += nbytes
            out[nm] = block.copy() if c == 1 else block.reshape(points, c).copy()
    else:
        raise PcdError(f"{path}: line {ln}: DATA must be ascii, binary or binary_compressed: {line!r}")
    return {k: v for k, v in out.items() if not k.startswith("_pad")}


def read_pcd(path) -> np.ndarray:
    """The xyz of a PCD file as (N, 3) float32 (NaN rows kept, as PCL keeps them)."""
    fields = read_pcd_fields(path)
    missing = [c for c in "xyz" if c not in fields]
    if missing:
        raise PcdError(f"{path}: FIELDS has no {', '.join(missing)} (fields: {sorted(fields)})")
    return np.stack([fields[c] for c in "xyz"], axis=1).astype(np.float32)


def pack_rgb(rgb) -> np.ndarray:
    """(N, 3) uint8 colours -> (N,) float32 PCL packed rgb."""
    rgb = np.asarray(rgb, np.uint32)
    packed = (rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]
    return packed.astype(np.uint32).view(np.float32)


def unpack_rgb(packed) -> np.ndarray:
    """(N,) PCL packed rgb (float32 or uint32) -> (N, 3) uint8."""
    bits = (
        np.asarray(packed).view(np.uint32)
        if np.asarray(packed).dtype == np.float32
        else np.asarray(packed, np.uint32)
    )
    return np.stack([(bits >> 16) & 255, (bits >> 8) & 255, bits & 255], axis=1).astype(np.uint8)


PACKED_COLOURS = ("rgb", "rgba")
"""Fields holding PCL's packed colour: float32 bits 0x00RRGGBB (0xAARRGGBB)."""


def narrow_int64(name: str, values: np.ndarray) -> np.ndarray:
    """A 64-bit integer field as its 32-bit type where every value fits (PCD and PLY files here
    hold integers of at most 4 bytes, as PCL and Open3D read them); ValueError where one does not.
    Other arrays are returned as they are."""
    if values.dtype.kind not in "ui" or values.dtype.itemsize != 8:
        return values
    small = np.iinfo(np.uint32 if values.dtype.kind == "u" else np.int32)
    if values.size and (values.min() < small.min or values.max() > small.max):
        raise ValueError(f"field {name!r}: {values.dtype} values past {small.dtype}'s range (integer "
                         "fields are written with at most 4 bytes)")
    return values.astype(small.dtype)


def _pcd_column(name: str, values: np.ndarray) -> np.ndarray:
    """An extra field as the PCD stores it: a packed colour as its float32 bits (PCL's TYPE F
    rgb), integers in their own type (TYPE U / I, SIZE 1, 2 or 4; 64-bit ones narrowed to 32
    where every value fits), bools as uint8, float64 as F 8, every other number float32."""
    if name in PACKED_COLOURS and values.dtype in (np.uint32, np.float32):
        return values.astype(np.float32) if values.dtype == np.float32 else values.view(np.float32)
    if values.dtype == bool:
        return values.astype(np.uint8)
    if values.dtype.kind in "ui":
        values = narrow_int64(name, values)
        return values.astype(values.dtype.newbyteorder("<"))
    if values.dtype == np.float64:
        return values.astype("<f8")
    return values.astype("<f4")


def write_pcd(path, points, *, rgb=None, extra: dict | None = None, binary: bool = True) -> Path:
    """Write an unorganised cloud (HEIGHT 1) atomically.

    Args:
      path: output file.
      points: (N, 3) float, metres.
      rgb: optional (N, 3) uint8 colours, written as PCL's packed `rgb` field.
      extra: optional {name: (N,) array} further scalar fields (e.g. "zms_norm", "label"), each
        in its own type (`_pcd_column`: integers TYPE U / I, float64 F 8, packed `rgb` / `rgba`
        as PCL's float bits).
      binary: DATA binary (default, compact and exact) or ascii.
    """
    pts = np.asarray(points, np.float32)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    n = len(pts)
    cols = [("x", pts[:, 0]), ("y", pts[:, 1]), ("z", pts[:, 2])]
    if rgb is not None:
        rgb = np.asarray(rgb)
        if rgb.shape != (n, 3):
            raise ValueError(f"rgb must have shape ({n}, 3), got {rgb.shape}")
        cols.append(("rgb", pack_rgb(rgb)))
    for name, values in (extra or {}).items():
        values = np.asarray(values)
        if values.shape != (n,):
            raise ValueError(f"extra field {name!r} must have shape ({n},), got {values.shape}")
        cols.append((name, _pcd_column(name, values)))
    if not binary:
        # As PCL's own ascii writer does: packed colours as their uint32 bits (TYPE U), which
        # Open3D and PCL parse back exactly; a float32 with those bits would print as a denormal.
        cols = [(c, v.view(np.uint32) if c in PACKED_COLOURS else v) for c, v in cols]
    types = [{"u": "U", "i": "I"}.get(v.dtype.kind, "F") for _, v in cols]
    k = len(cols)
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\n"
        "VERSION 0.7\n"
        f"FIELDS {' '.join(c for c, _ in cols)}\n"
        f"SIZE {' '.join(str(v.dtype.itemsize) for _, v in cols)}\n"
        f"TYPE {' '.join(types)}\n"
        f"COUNT {' '.join(['1'] * k)}\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\n"
        f"DATA {'binary' if binary else 'ascii'}\n"
    )
    with atomic_open(path, "wb") as f:
        f.write(header.encode("ascii"))
        if binary:
            table = np.empty(n, dtype=[(c, v.dtype) for c, v in cols])
            for c, v in cols:
                table[c] = v
            f.write(table.tobytes())
        elif n:
            fmt = [{"U": "%u", "I": "%d"}.get(t, "%.17g" if v.dtype == np.float64 else "%.9g")
                   for t, (_, v) in zip(types, cols)]
            table = np.empty((n, k), dtype=object)
            for j, (_, v) in enumerate(cols):
                table[:, j] = v.astype(np.int64) if types[j] in "UI" else v.astype(np.float64)
            np.savetxt(f, table, fmt=fmt)
    return Path(path)


__all__ = [
    "PACKED_COLOURS", "PcdError", "lzf_decompress", "lzf_decompress_python", "narrow_int64", "pack_rgb",
    "read_pcd", "read_pcd_fields", "unpack_rgb", "write_pcd"
]
