"""PLY point clouds: read ascii / binary (little and big endian) vertices, write binary or ascii."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxzms.io.atomic import atomic_open

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


class PlyError(ValueError):
    """A malformed PLY file; the message names the file and the header line."""


def read_ply_vertices(path) -> dict[str, np.ndarray]:
    """The vertex properties of a PLY file as {name: (N,) array} (faces, if any, are ignored)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such PLY file: {path}")
    raw = path.read_bytes()
    end = raw.find(b"end_header")
    if not raw.startswith(b"ply") or end < 0:
        raise PlyError(f"{path}: not a PLY file (no 'ply' magic or no end_header)")
    body_start = raw.index(b"\n", end) + 1
    lines = raw[:end].decode("ascii", errors="replace").splitlines()
    fmt, elements, current = None, [], None
    for lineno, line in enumerate(lines, 1):
        words = line.split()
        if not words or words[0] in ("ply", "comment", "obj_info"):
            continue
        if words[0] == "format":
            if len(words) < 2 or words[1] not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise PlyError(f"{path}: line {lineno}: unknown format: {line!r}")
            fmt = words[1]
        elif words[0] == "element":
            try:
                current = (words[1], int(words[2]), [])
            except (IndexError, ValueError):
                raise PlyError(f"{path}: line {lineno}: bad element line: {line!r}") from None
            elements.append(current)
        elif words[0] == "property":
            if current is None:
                raise PlyError(f"{path}: line {lineno}: property before any element: {line!r}")
            if words[1] == "list":
                current[2].append((words[-1], None))
            elif len(words) == 3 and words[1] in _PLY_TYPES:
                current[2].append((words[2], _PLY_TYPES[words[1]]))
            else:
                raise PlyError(f"{path}: line {lineno}: unsupported property: {line!r}")
        else:
            raise PlyError(f"{path}: line {lineno}: unknown header line: {line!r}")
    if fmt is None:
        raise PlyError(f"{path}: header has no format line")
    if not elements or elements[0][0] != "vertex":
        raise PlyError(f"{path}: the first element must be 'vertex', got {[e[0] for e in elements]}")
    _, count, props = elements[0]
    if any(t is None for _, t in props):
        raise PlyError(f"{path}: list properties on vertices are not supported")
    body = raw[body_start:]
    if fmt == "ascii":
        rows = body.decode("ascii", errors="replace").split("\n")[:count]
        try:
            table = np.array([r.split()[: len(props)] for r in rows], dtype=np.float64)
        except ValueError:
            raise PlyError(f"{path}: ascii vertex data is ragged or not numeric") from None
        if table.shape != (count, len(props)):
            raise PlyError(f"{path}: expected {count} vertices of {len(props)} values")
        return {name: table[:, j].astype(t) for j, (name, t) in enumerate(props)}
    order = "<" if fmt == "binary_little_endian" else ">"
    dtype = np.dtype([(name, order + t) for name, t in props])
    if len(body) < count * dtype.itemsize:
        raise PlyError(f"{path}: binary vertex data is {len(body)} bytes, needs {count * dtype.itemsize}")
    arr = np.frombuffer(body, dtype=dtype, count=count)
    return {name: arr[name].astype(arr[name].dtype.newbyteorder("=")) for name, _ in props}


def read_ply(path) -> np.ndarray:
    """The vertex xyz of a PLY file as (N, 3) float32."""
    v = read_ply_vertices(path)
    missing = [c for c in "xyz" if c not in v]
    if missing:
        raise PlyError(f"{path}: vertices have no {', '.join(missing)} property")
    return np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float32)


def write_ply(path, points, *, rgb=None, binary: bool = True) -> Path:
    """Write points (and optional (N, 3) uint8 colours) as a PLY vertex cloud, atomically."""
    pts = np.asarray(points, np.float32)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if rgb is not None:
        rgb = np.asarray(rgb, np.uint8)
        if rgb.shape != pts.shape:
            raise ValueError(f"rgb must have shape {pts.shape}, got {rgb.shape}")
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    table = np.empty(len(pts), dtype=fields)
    table["x"], table["y"], table["z"] = pts.T
    if rgb is not None:
        table["red"], table["green"], table["blue"] = rgb.T
    names = {"<f4": "float", "u1": "uchar"}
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
            fmt = ["%.9g"] * 3 + (["%d"] * 3 if rgb is not None else [])
            np.savetxt(f, np.array([list(r) for r in table.tolist()], dtype=object), fmt=fmt)
    return Path(path)
