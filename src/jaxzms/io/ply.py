"""PLY point clouds: read any PLY's vertices (`plyfile`), write binary (default) or ascii."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxzms.io.atomic import atomic_open
from jaxzms.io.pcd import PACKED_COLOURS, narrow_int64


class PlyError(ValueError):
    """A malformed PLY file; the message names the file and the header line."""


def read_ply_vertices(path) -> dict[str, np.ndarray]:
    """The vertex properties of a PLY file as {name: (N,) array} (`plyfile`: ascii, binary
    little and big endian, elements in any order; other elements and list properties are
    ignored)."""
    import plyfile

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such PLY file: {path}")
    with open(path, "rb") as f:
        if f.read(3) != b"ply":
            raise PlyError(f"{path}: not a PLY file (no 'ply' magic)")
        f.seek(0)
        try:
            data = plyfile.PlyData.read(f, mmap=False)
        except plyfile.PlyHeaderParseError as err:
            raise PlyError(f"{path}: {_header_problem(path, err)}") from None
        except (plyfile.PlyParseError, ValueError, EOFError) as err:
            raise PlyError(f"{path}: cannot read its data: {err}") from None
    names = [e.name for e in data.elements]
    if "vertex" not in names:
        raise PlyError(f"{path}: no 'vertex' element (elements: {names})")
    table = data["vertex"].data
    return {
        name: np.asarray(table[name]).astype(table.dtype[name].newbyteorder("="))
        for name in table.dtype.names
        if table.dtype[name].kind != "O"  # list properties
    }


def _header_problem(path: Path, err) -> str:
    """A plyfile header error as "line N: what: the line"."""
    line = err.line if isinstance(err.line, int) else None
    if line is None:
        return f"bad header: {err.message}"
    with open(path, "rb") as f:
        lines = f.read(65536).split(b"\n")
    text = lines[line - 1].decode("ascii", errors="replace").strip() if 0 < line <= len(lines) else ""
    what = "unsupported property" if text.startswith("property") else "bad header line"
    message = err.message.split(" not in [")[0] + (" is unknown" if " not in [" in err.message else "")
    return f"line {line}: {what}: {text!r} ({message})"


def read_ply(path) -> np.ndarray:
    """The vertex xyz of a PLY file as (N, 3) float32."""
    v = read_ply_vertices(path)
    missing = [c for c in "xyz" if c not in v]
    if missing:
        raise PlyError(f"{path}: vertices have no {', '.join(missing)} property")
    return np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float32)


COLOUR_PROPERTIES = ("red", "green", "blue", "alpha")
"""Vertex properties written as uchar."""


PLY_TYPES = {"u1": "uchar", "i1": "char", "<u2": "uint16", "<i2": "short", "<u4": "uint", "<i4": "int",
             "<f4": "float", "<f8": "double"}
"""PLY's scalar property types by (little-endian) NumPy dtype string, named as Open3D 0.20's
reader knows them where it knows one (uchar, uint16, int, float, double; it skips char, short
and uint properties, which plyfile, MeshLab and CloudCompare read)."""


def _ply_type(name: str, values: np.ndarray) -> str:
    """A vertex property's dtype: uchar for `COLOUR_PROPERTIES`, integers (and bools) in their own
    width (64-bit ones narrowed to 32 where every value fits), float64 as double, else float."""
    if name in COLOUR_PROPERTIES or values.dtype == bool:
        return "u1"
    if values.dtype.kind in "ui":
        size = narrow_int64(name, values).dtype.itemsize
        return ("" if size == 1 else "<") + values.dtype.kind + str(size)
    return "<f8" if values.dtype == np.float64 else "<f4"


def write_ply(path, points, *, rgb=None, extra: dict | None = None, binary: bool = True) -> Path:
    """Write points (and optional (N, 3) uint8 colours, optional {name: (N,)} further vertex
    properties, each in its own type: `_ply_type`) as a PLY vertex cloud, atomically. A PCD's
    packed `rgb` / `rgba` in `extra` becomes red, green, blue (and alpha) uchar, the properties
    Open3D, MeshLab and CloudCompare read as colours."""
    pts = np.asarray(points, np.float32)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    extra = {k: np.asarray(v) for k, v in (extra or {}).items()}
    for name, values in extra.items():
        if values.shape != (len(pts),):
            raise ValueError(f"extra property {name!r} must have shape ({len(pts)},), got {values.shape}")
    for name in PACKED_COLOURS:  # packed colours unpacked into channels (an rgb argument wins)
        if name in extra:
            bits = extra.pop(name)
            bits = bits.view(np.uint32) if bits.dtype == np.float32 else bits.astype(np.uint32)
            if rgb is None:
                rgb = np.stack([(bits >> 16) & 255, (bits >> 8) & 255, bits & 255], 1)
            if name == "rgba" and "alpha" not in extra:
                extra["alpha"] = (bits >> 24) & 255
    if rgb is not None:
        rgb = np.asarray(rgb, np.uint8)
        if rgb.shape != pts.shape:
            raise ValueError(f"rgb must have shape {pts.shape}, got {rgb.shape}")
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        extra = {k: v for k, v in extra.items() if k not in ("red", "green", "blue")}
    fields += [(name, _ply_type(name, values)) for name, values in extra.items()]
    table = np.empty(len(pts), dtype=fields)
    table["x"], table["y"], table["z"] = pts.T
    if rgb is not None:
        table["red"], table["green"], table["blue"] = rgb.T
    for name, values in extra.items():
        colour = name in COLOUR_PROPERTIES and values.dtype.kind == "f"
        table[name] = np.clip(np.rint(values), 0, 255) if colour else values
    names = PLY_TYPES
    header = [
        "ply",
        f"format {'binary_little_endian' if binary else 'ascii'} 1.0",
        "comment written by jaxzms",
        f"element vertex {len(pts)}",
        *[f"property {names[t]} {n}" for n, t in fields],
        "end_header",
    ]
    with atomic_open(path, "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        if binary:
            f.write(table.tobytes())
        elif len(pts):
            fmt = ["%.17g" if t == "<f8" else "%.9g" if t == "<f4" else "%d" for _, t in fields]
            np.savetxt(f, np.array([list(r) for r in table.tolist()], dtype=object), fmt=fmt)
    return Path(path)


__all__ = [
    "COLOUR_PROPERTIES", "PLY_TYPES", "PlyError", "read_ply", "read_ply_vertices", "write_ply"
]
