"""Truncated signed distance fusion of depth views (Curless and Levoy 1996; KinectFusion; the
dense volume of VGN / GIGA and Open3D's `UniformTSDFVolume`), and the surface it holds.

    depth (V, H, W) + poses (V, 4, 4)
      -> every voxel centre projected into every view (nearest pixel)     `view_sdf`
      -> projective sdf = depth(pixel) - z_cam, truncated to [-trunc, trunc]; voxels more
         than trunc behind the surface and pixels with no depth are not observed
      -> weighted running average over the views                        `integrate`
      -> zero crossings between observed neighbours along x, y, z, interpolated linearly,
         normals from the TSDF's central-difference gradient            `extract_surface`

A noisy sensor's views disagree by a few millimetres (disparity noise, pose error); their union
as a cloud is a thick shell whose PCA normals scatter, while the fused field averages them into
one surface (noise falls as 1/sqrt(views)) and free-space votes of the other views erase a
single view's flying pixels.

Sign: positive in front of the surface (free space seen by the camera), negative behind, so the
gradient points out of the object. Values are metres (Open3D stores sdf / trunc instead).
Pure functions of fixed shapes: the grid's shape and the capacities are static, the views are
folded in one at a time (`lax.scan`), so memory is O(voxels) whatever the number of views.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxzms.kernels.camera import Intrinsics
from jaxzms.kernels.checks import float32_kernel
from jaxzms.kernels.occupancy import Grid, voxel_centres
from jaxzms.kernels.overflow import Overflow, flag

__all__ = ["TsdfSurface", "TsdfVolume", "Weighting", "extract_surface", "grid_over_box", "integrate",
           "view_sdf"]

Weighting = Literal["constant", "inverse_square"]
"""A measurement's weight: 1, or 1 / z^2 of the measured depth in metres (stereo noise grows as
z^2, so a far view counts less)."""


class TsdfVolume(NamedTuple):
    """A fused volume over a `Grid` (leading axes when vmapped).

    Attributes:
      tsdf: (nx, ny, nz) float32 truncated signed distance, metres, in [-trunc, trunc]; 0 where
        the weight is 0.
      weight: (nx, ny, nz) float32 accumulated weight (0: no view observed the voxel).
    """

    tsdf: jax.Array
    weight: jax.Array


class TsdfSurface(NamedTuple):
    """Zero-crossing points of a volume (rows past `count` are zero and masked).

    Attributes:
      points: (P, 3) float32, the grid's frame, metres.
      normals: (P, 3) float32 unit outward normals from the TSDF gradient (zero where
        `normal_valid` is False).
      valid: (P,) bool.
      normal_valid: (P,) bool: both voxels of the crossing had a gradient (central
        differences, one-sided beside an unobserved neighbour).
      count: () int32 crossings found (may exceed P: then VOXELS_FULL is set and rows past P
        were dropped).
      flags: () int32 `Overflow` code.
    """

    points: jax.Array
    normals: jax.Array
    valid: jax.Array
    normal_valid: jax.Array
    count: jax.Array
    flags: jax.Array


def grid_over_box(lower, upper, voxel: float, *, multiple: int = 8) -> Grid:
    """The grid whose voxels tile the box [lower, upper] (metres), each axis rounded up to a
    multiple of `multiple` voxels (host code: it fixes shapes)."""
    lo = np.asarray(lower, np.float64)
    hi = np.asarray(upper, np.float64)
    if lo.shape != (3,) or hi.shape != (3,) or not np.all(hi > lo):
        raise ValueError(f"the box needs lower < upper in x, y and z, got {lower} and {upper}")
    if not voxel > 0:
        raise ValueError(f"voxel must be > 0, got {voxel!r}")
    shape = tuple(int(-(-int(np.ceil((h - lo_k) / voxel - 1e-9)) // multiple) * multiple)
                  for lo_k, h in zip(lo, hi))
    return Grid(lo.astype(np.float32), float(voxel), shape)


@float32_kernel
def view_sdf(centres, depth, pose, intrinsics: Intrinsics, *, trunc: float, depth_min: float = 0.2,
             depth_max: float = 10.0, weighting: Weighting = "constant") -> tuple[jax.Array, jax.Array]:
    """One view's truncated projective sdf and weight at every point.

    Args:
      centres: (M, 3) float32 points (voxel centres), the frame of `pose`, metres.
      depth: (H, W) z-depth, metres (0, NaN, inf or outside [depth_min, depth_max]: no
        measurement: the ray says nothing, neither surface nor free space).
      pose: (4, 4) optical frame -> the points' frame.
      intrinsics: pinhole intrinsics of (H, W), pixel centres at integers (nearest pixel).
      trunc: truncation distance, metres.
      weighting: see `Weighting`.

    Returns:
      sdf: (M,) float32 min(depth - z_cam, trunc), metres (0 where unobserved).
      weight: (M,) float32 (0 where unobserved: outside the image, behind the camera, no depth,
        or more than `trunc` behind the measured surface).
    """
    c = jnp.asarray(centres, jnp.float32)
    pose = jnp.asarray(pose, jnp.float32)
    h, w = intrinsics.height, intrinsics.width
    q = (c - pose[:3, 3]) @ pose[:3, :3]  # R^T (p - t): into the optical frame
    z = q[:, 2]
    zs = jnp.where(z > 0, z, 1.0)
    u = jnp.round(intrinsics.fx * q[:, 0] / zs + intrinsics.cx).astype(jnp.int32)
    v = jnp.round(intrinsics.fy * q[:, 1] / zs + intrinsics.cy).astype(jnp.int32)
    inside = (z > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    d = jnp.asarray(depth, jnp.float32)[jnp.clip(v, 0, h - 1), jnp.clip(u, 0, w - 1)]
    measured = jnp.isfinite(d) & (d > 0) & (d >= depth_min) & (d <= depth_max)
    sdf = jnp.where(measured, d, 0.0) - z
    seen = inside & measured & (sdf >= -trunc)
    if weighting == "constant":
        wt = jnp.ones_like(z)
    elif weighting == "inverse_square":
        wt = 1.0 / jnp.where(measured, d, 1.0) ** 2
    else:
        raise ValueError(f"weighting must be 'constant' or 'inverse_square', got {weighting!r}")
    return jnp.where(seen, jnp.minimum(sdf, trunc), 0.0), jnp.where(seen, wt, 0.0)


@float32_kernel
def integrate(depth, poses, intrinsics: Intrinsics, grid: Grid, *, trunc: float, depth_min: float = 0.2,
              depth_max: float = 10.0, weighting: Weighting = "constant",
              volume: TsdfVolume | None = None) -> TsdfVolume:
    """Fuse views into a volume: per voxel, t <- (W t + w s) / (W + w), W <- W + w, view by view.

    Args:
      depth: (V, H, W) z-depth images, metres (invalid pixels as in `view_sdf`).
      poses: (V, 4, 4) optical frame -> the grid's frame (base_link).
      intrinsics: of (H, W).
      grid: the volume's `Grid` (static shape).
      trunc: truncation distance, metres (a few voxels; more than the depth noise).
      depth_min, depth_max, weighting: as `view_sdf`.
      volume: a volume of the same grid to fuse into (None: empty).

    Returns:
      TsdfVolume of `grid.shape`.
    """
    centres = voxel_centres(grid)
    m = centres.shape[0]
    if volume is None:
        volume = TsdfVolume(jnp.zeros(grid.shape, jnp.float32), jnp.zeros(grid.shape, jnp.float32))

    def step(carry, view):
        t, wsum = carry
        s, wv = view_sdf(centres, view[0], view[1], intrinsics, trunc=trunc, depth_min=depth_min,
                         depth_max=depth_max, weighting=weighting)
        total = wsum + wv
        t = jnp.where(wv > 0, (wsum * t + wv * s) / jnp.where(total > 0, total, 1.0), t)
        return (t, total), None

    init = (volume.tsdf.reshape(m), volume.weight.reshape(m))
    views = (jnp.asarray(depth, jnp.float32), jnp.asarray(poses, jnp.float32))
    (t, wsum), _ = jax.lax.scan(step, init, views)
    return TsdfVolume(t.reshape(grid.shape), wsum.reshape(grid.shape))


def _gradient(tsdf, observed, voxel):
    """(3, nx, ny, nz) gradient: central differences, one-sided where one neighbour of an axis
    was not observed (a narrow band cuts the far one); and (nx, ny, nz) bool: every axis had
    one (the voxel itself and at least one neighbour per axis observed)."""
    grads, ok = [], observed
    for a in range(3):
        pad = [(0, 0)] * 3
        pad[a] = (1, 1)
        t = jnp.pad(tsdf, pad)
        o = jnp.pad(observed, pad)
        n = t.shape[a]
        hi, lo = jax.lax.slice_in_dim(t, 2, n, axis=a), jax.lax.slice_in_dim(t, 0, n - 2, axis=a)
        ohi, olo = jax.lax.slice_in_dim(o, 2, n, axis=a), jax.lax.slice_in_dim(o, 0, n - 2, axis=a)
        up = jnp.where(ohi, hi, tsdf)  # a missing neighbour: the voxel itself, one-sided
        down = jnp.where(olo, lo, tsdf)
        span = (ohi.astype(jnp.float32) + olo.astype(jnp.float32)) * voxel
        grads.append((up - down) / jnp.where(span > 0, span, 1.0))
        ok &= ohi | olo
    return jnp.stack(grads), ok


@float32_kernel
def extract_surface(volume: TsdfVolume, grid: Grid, *, max_points: int, min_weight: float = 0.0,
                    max_jump: float | None = None) -> TsdfSurface:
    """The zero crossings of a fused volume, one point per crossed grid edge.

    An edge between voxel i and its +x (+y, +z) neighbour j crosses the surface when both have
    weight > `min_weight` and their signs differ (t_i > 0 >= t_j or t_j > 0 >= t_i); its point is
    c_i + t_i / (t_i - t_j) * voxel along the axis. Edges between values that jump by more than
    `max_jump` are not surfaces (the silhouette where a free +trunc meets an unseen -trunc).

    Args:
      volume: from `integrate`.
      grid: its grid.
      max_points: static capacity P of the output.
      min_weight: weight a voxel needs (e.g. 1.5 with constant weights: two views saw it).
      max_jump: largest |t_i - t_j| of a crossing, metres (None: no limit; the pipeline
        passes the truncation distance, so +trunc next to -trunc is no surface).

    Returns:
      TsdfSurface, edges in C order (axis slowest, then x, y, z).
    """
    t, wt = volume.tsdf, volume.weight
    observed = wt > min_weight
    jump = jnp.inf if max_jump is None else max_jump
    grad, grad_ok = _gradient(t, observed, grid.voxel)
    shape = grid.shape
    masks = []
    for a in range(3):
        nxt = jnp.roll(t, -1, axis=a)
        nobs = jnp.roll(observed, -1, axis=a)
        last = jnp.arange(shape[a]) == shape[a] - 1
        inner = ~last.reshape([-1 if k == a else 1 for k in range(3)])
        cross = (t > 0) != (nxt > 0)
        masks.append(observed & nobs & inner & cross & (jnp.abs(t - nxt) <= jump))
    mask = jnp.stack(masks).reshape(-1)
    count = mask.sum().astype(jnp.int32)
    (edge,) = jnp.nonzero(mask, size=max_points, fill_value=0)
    valid = jnp.arange(max_points) < count
    m = int(np.prod(shape))
    axis, cell = edge // m, edge % m
    strides = jnp.array([shape[1] * shape[2], shape[2], 1])
    idx = jnp.stack([cell // strides[0], (cell // strides[1]) % shape[1], cell % shape[2]], -1)
    step = jax.nn.one_hot(axis, 3, dtype=jnp.int32)
    nidx = jnp.minimum(idx + step, jnp.array(shape) - 1)
    flat_t, flat_g, flat_ok = t.reshape(-1), grad.reshape(3, -1), grad_ok.reshape(-1)
    ncell = (nidx * strides).sum(-1)
    t0, t1 = flat_t[cell], flat_t[ncell]
    frac = t0 / jnp.where(t0 != t1, t0 - t1, 1.0)
    centre = jnp.asarray(grid.origin, jnp.float32) + (idx.astype(jnp.float32) + 0.5) * grid.voxel
    points = centre + (frac * grid.voxel)[:, None] * step.astype(jnp.float32)
    g = (1 - frac)[:, None] * flat_g[:, cell].T + frac[:, None] * flat_g[:, ncell].T
    norm = jnp.linalg.norm(g, axis=-1)
    normal_valid = valid & flat_ok[cell] & flat_ok[ncell] & (norm > 0)
    normals = jnp.where(normal_valid[:, None], g / jnp.where(norm > 0, norm, 1.0)[:, None], 0.0)
    points = jnp.where(valid[:, None], points, 0.0)
    flags = flag(count > max_points, Overflow.VOXELS_FULL)
    return TsdfSurface(points, normals, valid, normal_valid, count, flags)
