"""Host-level helpers around the kernels: NumPy in, NumPy out, capacities chosen for you."""

from __future__ import annotations

import dataclasses
import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxzms.kernels import neighbours
from jaxzms.kernels._checks import positive
from jaxzms.kernels.normals import estimate_normals
from jaxzms.kernels.zms import zero_moment_shift
from jaxzms.kernels.voxel import voxel_down_sample


@functools.cache
def _jitted_zms():
    return jax.jit(zero_moment_shift, static_argnames=("max_nn",))


@functools.cache
def _jitted_normals():
    return jax.jit(estimate_normals, static_argnames=("max_nn",))


@functools.cache
def _jitted_fullest_cell(batched: bool = False):
    """Jitted fullest-cell count of (points, radius, use); `batched`: over leading scenes."""
    def fullest(points, radius, use):
        points = jnp.asarray(points, jnp.float32)
        return neighbours.fullest_cell(jnp.where(use[:, None], points, 0.0), use, radius)

    return jax.jit(jax.vmap(fullest, in_axes=(0, None, 0)) if batched else fullest)


def _usable(points: np.ndarray, valid) -> np.ndarray:
    """(N,) rows the kernels use: finite and in the caller's mask."""
    use = np.all(np.isfinite(points), axis=1)
    return use if valid is None else use & np.asarray(valid, bool)


def fullest_cell(points, radius: float, *, valid=None) -> int:
    """Most points in one slot of the ZMS cell grid at `radius` (a sort-free pre-pass)."""
    pts = np.asarray(points)
    if len(pts) == 0:
        return 0
    return int(_jitted_fullest_cell()(pts, float(radius), _usable(pts, valid)))


def first_capacity(points, radius: float, *, valid=None, at_least: int = 16) -> int:
    """A ZMS `max_nn` under which no grid cell is truncated: the fullest cell, rounded up to a
    power of two. With it the ball sums are exact, even where a ball holds more than `max_nn`
    points (the kernel flags those balls; nothing of them was cut)."""
    return next_pow2(max(at_least, fullest_cell(points, radius, valid=valid)))


@functools.cache
def _jitted_voxel():
    return jax.jit(voxel_down_sample, static_argnames=("max_voxels",))


@dataclasses.dataclass(frozen=True)
class ZmsReport:
    """Exact ZMS of a cloud, with the capacity that made it exact.

    Attributes:
      shift: (N, 3) float32, metres, n_rho per point (zeros for invalid points).
      moment: (N, 3) float32, metres, the zero moment M0 per point.
      count: (N,) int32, points in each closed ball, the point included.
      valid: (N,) bool, points that were used (finite and in the caller's mask).
      radius: rho, metres.
      max_nn: the capacity the answer was computed with (>= the fullest grid cell; a ball may
        hold more).
      attempts: kernel runs it took.
    """

    shift: np.ndarray
    moment: np.ndarray
    count: np.ndarray
    valid: np.ndarray
    radius: float
    max_nn: int
    attempts: int

    @property
    def norm(self) -> np.ndarray:
        """(N,) |n_rho|, LoCoMo's L1 curvature cue, metres."""
        return np.linalg.norm(self.shift, axis=1)


def compiled_once(cache: dict, key, jitted, *args):
    """(`jitted` lowered and compiled for `args` (arrays or ShapeDtypeStructs), compile seconds,
    0 when `key` was compiled before). JAX does not cache `lower().compile()`, so without this
    equal shapes would compile again."""
    if key in cache:
        return cache[key], 0.0
    t0 = time.perf_counter()
    cache[key] = jitted.lower(*args).compile()
    return cache[key], time.perf_counter() - t0


def next_pow2(x: int) -> int:
    """Smallest power of two >= x (1 for x <= 1): capacities, so each compiles once."""
    return 1 << max(0, int(x) - 1).bit_length()


def zms(points, radius: float, *, valid=None, max_nn: int = 64) -> ZmsReport:
    """Exact Zero Moment Shift of a cloud, in one kernel run.

    The kernel is exact wherever no grid cell holds more than `max_nn` points (cells are what
    it scans; a ball's size alone cuts nothing). A sort-free pre-pass counts the fullest cell,
    so the one run uses a capacity at least that large: the answer is exact by construction.
    The kernel's `overflow` flags (balls of more than `max_nn` points) are therefore not used
    here. Capacities are powers of two, so each compiles once per cloud size.

    Args:
      points: (N, 3) array-like, metres; NaN / inf rows are invalid.
      radius: rho, metres, > 0.
      valid: optional (N,) bool mask.
      max_nn: smallest capacity used.

    Returns:
      ZmsReport (NumPy arrays).
    """
    pts = np.asarray(points)
    _check_cloud(pts, valid)
    positive("radius", radius)
    cap = max(int(max_nn), first_capacity(pts, radius, valid=valid))
    res = jax.device_get(_jitted_zms()(pts, float(radius), valid=valid, max_nn=cap))
    return ZmsReport(res.shift, res.moment, res.count, _usable(pts, valid), float(radius), cap, 1)


def _check_cloud(pts: np.ndarray, valid) -> None:
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    if valid is not None and np.shape(valid) != (len(pts),):
        raise ValueError(f"valid must have shape ({len(pts)},), got {np.shape(valid)}")


def normals(points, radius: float, *, valid=None, viewpoint=None, max_nn: int = 64):
    """Exact PCA normals over the closed radius ball, in one run (capacity as `zms`): NumPy
    `Normals`.

    Args:
      points: (N, 3) array-like, metres; NaN / inf rows are invalid.
      radius: ball radius, metres, > 0.
      valid: optional (N,) bool mask.
      viewpoint: optional (3,) point to orient the normals towards.
      max_nn: smallest capacity used.
    """
    pts = np.asarray(points)
    _check_cloud(pts, valid)
    positive("radius", radius)
    vp = None if viewpoint is None else np.asarray(viewpoint, np.float32)
    cap = max(int(max_nn), first_capacity(pts, radius, valid=valid))
    return jax.device_get(_jitted_normals()(pts, float(radius), valid=valid, max_nn=cap, viewpoint=vp))


def voxel(points, voxel_size: float, *, valid=None) -> np.ndarray:
    """Voxel-grid downsample on the host: (M, 3) float32 centroids (NumPy)."""
    pts = np.asarray(points)
    _check_cloud(pts, valid)
    positive("voxel_size", voxel_size)  # inside the jitted kernel it is traced: unchecked
    res = jax.device_get(_jitted_voxel()(pts, float(voxel_size), valid=valid))
    return res.points[: int(res.count)]
