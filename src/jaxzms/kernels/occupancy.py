"""Free, occupied and unknown space from depth views, by ray carving on a voxel grid.

A voxel is *seen free* when some view's ray through it hit a surface farther away: the camera saw
past it. Voxels near the sensed cloud are *occupied* (the cloud stands for them). Everything else
above the bench is *unknown*: the underside and the back of an object, its inside, the shadows no
view saw into. A grasp whose fingers or palm sweep through unknown space may meet a part that no
camera saw, so the ranking treats unknown voxels as obstacles, as it treats the cloud.

Pure, fixed-shape functions of the grid's static shape: jit them, vmap them over worlds.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxzms.kernels.camera import Intrinsics
from jaxzms.kernels.checks import float32_kernel

__all__ = ["Grid", "SpaceMap", "grid_around", "voxel_centres", "seen_free", "near_cloud", "space_map"]


class Grid(NamedTuple):
    """An axis-aligned voxel grid.

    Attributes:
      origin: (3,) the lower corner of voxel (0, 0, 0), metres.
      voxel: edge length, metres.
      shape: (nx, ny, nz) voxels per axis (static: it fixes array shapes).
    """

    origin: np.ndarray
    voxel: float
    shape: tuple[int, int, int]


class SpaceMap(NamedTuple):
    """What the views say of every voxel of a `Grid`, flattened in C order (x slowest).

    Attributes:
      centre: (M, 3) voxel centres, metres.
      free: (M,) bool, seen free by at least one view.
      occupied: (M,) bool, within one voxel of a cloud point.
      unknown: (M,) bool, neither, and above the bench top plus `clearance`.
    """

    centre: jax.Array
    free: jax.Array
    occupied: jax.Array
    unknown: jax.Array


def grid_around(points, *, voxel: float, margin_xy: float, height: float, bench_z: float = 0.0,
                max_voxels: int = 400_000, multiple: int = 16) -> Grid:
    """The grid over a cloud's bounding box grown by `margin_xy` in x and y, from the bench top
    up to `height` above the cloud's top, each axis rounded up to a multiple of `multiple`
    voxels so that clouds of similar size share one compiled shape (host code: it fixes
    shapes). Raises ValueError if it would exceed `max_voxels` (a cloud in millimetres, say)."""
    p = np.asarray(points, np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        raise ValueError(f"points must be a non-empty (N, 3) array, got shape {p.shape}")
    if not voxel > 0:
        raise ValueError(f"voxel must be > 0, got {voxel!r}")
    lo = np.array([p[:, 0].min() - margin_xy, p[:, 1].min() - margin_xy, bench_z])
    hi = np.array([p[:, 0].max() + margin_xy, p[:, 1].max() + margin_xy, p[:, 2].max() + height])
    shape = tuple(int(-(-v // multiple) * multiple) for v in np.maximum(np.ceil((hi - lo) / voxel), 1))
    if int(np.prod(shape)) > max_voxels:
        raise ValueError(f"the space grid would hold {int(np.prod(shape)):,} voxels of {voxel * 1e3:g} mm "
                         f"(> {max_voxels:,}): is the cloud in metres?")
    return Grid(lo.astype(np.float32), float(voxel), shape)


def voxel_centres(grid: Grid) -> jax.Array:
    """(M, 3) float32 centres of every voxel, C order."""
    axes = [grid.origin[k] + (jnp.arange(grid.shape[k], dtype=jnp.float32) + 0.5) * grid.voxel
            for k in range(3)]
    return jnp.stack(jnp.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


@float32_kernel
def seen_free(centres, depth, poses, intrinsics: Intrinsics, *, depth_min: float = 0.2,
              depth_max: float = 10.0, band: float = 0.004) -> jax.Array:
    """(M,) bool: some view's ray through the point hit a surface more than `band` beyond it.

    Args:
      centres: (M, 3) points, the frame of `poses` (base_link), metres.
      depth: (V, H, W) z-depth images, metres (0, NaN, inf or out of [depth_min, depth_max]:
        no measurement, which frees nothing).
      poses: (V, 4, 4) optical frame -> the points' frame.
      intrinsics: pinhole intrinsics of (H, W).
      band: a point this close in front of the measured surface is not called free (the
        surface's own voxels, depth noise), metres.
    """
    depth = jnp.asarray(depth, jnp.float32)
    poses = jnp.asarray(poses, jnp.float32)
    c = jnp.asarray(centres, jnp.float32)
    h, w = intrinsics.height, intrinsics.width

    def one(d, pose):
        rot, t = pose[:3, :3], pose[:3, 3]
        q = (c - t) @ rot  # into the optical frame: R^T (p - t)
        z = q[:, 2]
        zs = jnp.where(z > 1e-6, z, 1.0)
        u = jnp.floor(intrinsics.fx * q[:, 0] / zs + intrinsics.cx).astype(jnp.int32)
        v = jnp.floor(intrinsics.fy * q[:, 1] / zs + intrinsics.cy).astype(jnp.int32)
        inside = (z >= depth_min) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        hit = d[jnp.clip(v, 0, h - 1), jnp.clip(u, 0, w - 1)]
        measured = jnp.isfinite(hit) & (hit >= depth_min) & (hit <= depth_max)
        return inside & measured & (z < hit - band)

    return jnp.any(jax.vmap(one)(depth, poses), axis=0)


@float32_kernel
def near_cloud(points, valid, grid: Grid) -> jax.Array:
    """(M,) bool: voxels within one voxel (26-neighbourhood) of a valid cloud point."""
    idx = jnp.floor((jnp.asarray(points, jnp.float32) - grid.origin) / grid.voxel).astype(jnp.int32)
    shape = jnp.array(grid.shape)
    ok = jnp.asarray(valid) & jnp.all((idx >= 0) & (idx < shape), axis=1)
    flat = jnp.where(ok, (idx[:, 0] * grid.shape[1] + idx[:, 1]) * grid.shape[2] + idx[:, 2], -1)
    occ = jnp.zeros(int(np.prod(grid.shape)), jnp.float32).at[flat].max(
        jnp.where(ok, 1.0, 0.0), mode="drop").reshape(grid.shape)
    grown = jax.lax.reduce_window(occ, 0.0, jax.lax.max, (3, 3, 3), (1, 1, 1), "SAME")
    return grown.reshape(-1) > 0


@float32_kernel
def space_map(points, valid, depth, poses, intrinsics: Intrinsics, grid: Grid, *, depth_min: float = 0.2,
              depth_max: float = 10.0, band: float = 0.004, bench_z: float = 0.0,
              clearance: float = 0.002) -> SpaceMap:
    """Free / occupied / unknown voxels of `grid` from a cloud and the views that made it.

    Args:
      points: (N, 3) the sensed cloud, valid: (N,) bool.
      depth, poses, intrinsics, depth_min, depth_max, band: as `seen_free`.
      grid: from `grid_around` (static shape).
      bench_z, clearance: voxels whose centre lies below bench_z + clearance are neither
        (the bench has its own test).
    """
    centre = voxel_centres(grid)
    free = seen_free(centre, depth, poses, intrinsics, depth_min=depth_min, depth_max=depth_max, band=band)
    occupied = near_cloud(points, valid, grid)
    above = centre[:, 2] > bench_z + clearance
    return SpaceMap(centre, free, occupied, above & ~free & ~occupied)
