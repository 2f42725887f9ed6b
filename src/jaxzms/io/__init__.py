"""Point-cloud files: PCD, PLY, the thesis's zms_array.txt and ZM clouds, and npz bundles.

Every writer is atomic (a temporary file renamed into place), so an interrupted run never
leaves a torn file behind; `folders` does the same for whole output folders (staged beside,
swapped in; summary.json last, as the completion marker readers check).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from jaxzms.io import folders
from jaxzms.io.atomic import atomic_open
from jaxzms.io.pcd import PcdError, pack_rgb, read_pcd, read_pcd_fields, unpack_rgb, write_pcd
from jaxzms.io.ply import PlyError, read_ply, read_ply_vertices, write_ply

WHITE = (255, 255, 255)
BLACK = (0, 0, 0)
RED = (255, 0, 0)

__all__ = [
    "PcdError", "PlyError", "pack_rgb", "unpack_rgb", "read_cloud", "read_cloud_fields", "read_pcd",
    "read_pcd_fields",
    "read_ply", "read_ply_vertices", "write_cloud", "write_pcd", "write_ply", "write_zms_array",
    "read_zms_array", "write_zm_cloud", "write_zms_demo", "write_npz", "folders",
]


def read_cloud(path) -> np.ndarray:
    """(N, 3) float32 points from a .pcd, .ply, .npy or .xyz/.txt ("x y z" rows) file, or from
    a jaxzms output folder (its cloud.pcd).

    A folder, and the cloud.pcd of one, must be complete (`folders.check_complete`: its
    summary.json, written last, present and its files there): a run killed mid-write is refused,
    not read as whole."""
    path = Path(path)
    suffix = path.suffix.lower()
    if path.is_dir():
        return read_pcd(folders.folder_cloud(path))
    if not path.exists() and not suffix:
        raise FileNotFoundError(f"no such file or folder: {path}")
    if path.name == folders.CLOUD and path.is_file():
        folders.check_complete(path.parent)
    if suffix == ".pcd":
        return read_pcd(path)
    if suffix == ".ply":
        return read_ply(path)
    if suffix not in (".npy", ".xyz", ".txt"):
        raise ValueError(f"{path}: unknown point-cloud format {suffix!r} (use .pcd, .ply, .npy, .xyz)")
    if not path.is_file():
        raise FileNotFoundError(f"no such point-cloud file: {path}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # loadtxt's "input contained no data"
            pts = np.load(path, allow_pickle=False) if suffix == ".npy" else np.loadtxt(path, ndmin=2)
    except (ValueError, OSError, EOFError) as err:
        raise ValueError(f"{path}: cannot read it as {suffix} points ({err})") from None
    pts = np.asarray(pts)
    if suffix != ".npy":
        pts = pts[:, :3] if pts.size else pts.reshape(0, 3)
    if pts.dtype.kind not in "fiu":
        raise ValueError(f"{path}: expected numbers, got an array of dtype {pts.dtype}")
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"{path}: expected (N, 3) points, got shape {pts.shape}")
    return pts.astype(np.float32)


def read_cloud_fields(path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A cloud file's points and every other per-point field: ((N, 3) float32 as `read_cloud`,
    {name: (N,) array}) from a PCD's FIELDS or a PLY's vertex properties (fields of COUNT > 1
    dropped); .npy / .xyz files and output folders have none."""
    points = read_cloud(path)
    path = Path(path)
    suffix = path.suffix.lower()
    if path.is_dir() or suffix not in (".pcd", ".ply"):
        return points, {}
    table = read_pcd_fields(path) if suffix == ".pcd" else read_ply_vertices(path)
    return points, {k: v for k, v in table.items() if k not in ("x", "y", "z") and np.ndim(v) == 1}


def write_cloud(path, points, *, rgb=None, fields: dict | None = None) -> Path:
    """Write a cloud by suffix: .pcd (binary) or .ply (binary), with optional (N,) `fields`
    (`read_cloud_fields`'s), each in its own type: integers as integers (a uint32 `label` as
    PCD TYPE U / PLY uint), float64 as double, other numbers float32; a packed `rgb` as PCL's
    float bits in a PCD and as red / green / blue uchar in a PLY (the colours Open3D reads)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".pcd":
        return write_pcd(path, points, rgb=rgb, extra=fields)
    if suffix == ".ply":
        return write_ply(path, points, rgb=rgb, extra=fields)
    raise ValueError(f"{path}: unknown point-cloud format {suffix!r} (use .pcd or .ply)")


def write_zms_array(path, shift) -> Path:
    """The thesis's zms_array.txt: one "x y z" ZMS row per point, in cloud order, metres."""
    shift = np.asarray(shift, np.float64)
    if shift.ndim != 2 or shift.shape[1] != 3:
        raise ValueError(f"shift must have shape (N, 3), got {shift.shape}")
    with atomic_open(path, "w") as f:
        np.savetxt(f, shift, fmt="%.9g")
    return Path(path)


def read_zms_array(path) -> np.ndarray:
    """Read a zms_array.txt back as (N, 3) float64."""
    return np.loadtxt(path, ndmin=2).reshape(-1, 3)


def write_zm_cloud(path, points, moment, *, binary: bool = True) -> Path:
    """The thesis's ZM cloud: the cloud in white followed by its ZM points in black (PCD, rgb)."""
    points = np.asarray(points, np.float32)
    moment = np.asarray(moment, np.float32)
    if points.shape != moment.shape:
        raise ValueError(f"points {points.shape} and moment {moment.shape} must match")
    n = len(points)
    rgb = np.concatenate([np.tile(WHITE, (n, 1)), np.tile(BLACK, (n, 1))]).astype(np.uint8)
    return write_pcd(path, np.concatenate([points, moment]), rgb=rgb, binary=binary)


def write_zms_demo(path, points, index: int, radius: float, moment) -> Path:
    """The thesis's demo cloud for one point: its ball in white, the point red, its ZM black."""
    points = np.asarray(points, np.float32)
    if not 0 <= index < len(points):
        raise ValueError(f"index must be in [0, {len(points)}), got {index}")
    x = points[index]
    ball = points[np.sum((points - x) ** 2, axis=1) <= np.float32(radius) ** 2]
    ball = ball[np.any(ball != x, axis=1)]
    pts = np.concatenate([ball, x[None], np.asarray(moment, np.float32)[index][None]])
    rgb = np.array([WHITE] * len(ball) + [RED, BLACK], np.uint8)
    return write_pcd(path, pts, rgb=rgb)


def write_npz(path, **arrays) -> Path:
    """Write arrays to a compressed .npz atomically."""
    with atomic_open(path, "wb") as f:
        np.savez_compressed(f, **arrays)
    return Path(path)
