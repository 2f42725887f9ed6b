"""Host-level helpers around the kernels: NumPy in, NumPy out, capacities chosen for you."""

from __future__ import annotations

import dataclasses
import functools

import jax
import numpy as np

from jaxzms.capacity import Capacities, RunOutcome, cell_capacity_for, run_growing, timed_call, usable_rows
from jaxzms.kernels.checks import positive
from jaxzms.kernels.neighbours import walk_backend
from jaxzms.kernels.normals import estimate_normals
from jaxzms.kernels.overflow import reduce_flags
from jaxzms.kernels.voxel import voxel_backend, voxel_down_sample
from jaxzms.kernels.zms import zero_moment_shift


@functools.cache
def _jitted_zms():
    return jax.jit(zero_moment_shift, static_argnames=("cell_capacity", "impl"))


@functools.cache
def _jitted_normals():
    return jax.jit(estimate_normals, static_argnames=("cell_capacity", "impl"))


@functools.cache
def _jitted_voxel():
    return jax.jit(voxel_down_sample, static_argnames=("max_voxels", "impl"))


@dataclasses.dataclass(frozen=True)
class ZmsReport:
    """Exact ZMS of a cloud, with the capacity that made it exact.

    Attributes:
      shift: (N, 3) float32, metres, n_rho per point (zeros for invalid points).
      moment: (N, 3) float32, metres, the zero moment M0 per point.
      count: (N,) int32, points in each closed ball, the point included.
      valid: (N,) bool, points that were used (finite and in the caller's mask).
      radius: rho, metres.
      cell_capacity: the capacity the answer was computed with (>= the fullest grid cell; a
        ball may hold more).
      attempts: kernel runs it took (1 unless a cell was cut: the pre-pass sizes it).
    """

    shift: np.ndarray
    moment: np.ndarray
    count: np.ndarray
    valid: np.ndarray
    radius: float
    cell_capacity: int
    attempts: int

    @property
    def norm(self) -> np.ndarray:
        """(N,) |n_rho|, LoCoMo's L1 curvature cue, metres."""
        return np.linalg.norm(self.shift, axis=1)

    @property
    def max_nn(self) -> int:
        """The old name of `cell_capacity` (deprecated)."""
        return self.cell_capacity


def zms(points, radius: float, *, valid=None, cell_capacity: int = 64, impl: str = "auto") -> ZmsReport:
    """Exact Zero Moment Shift of a cloud, in one kernel run.

    The kernel is exact wherever no grid cell holds more than `cell_capacity` points (cells are
    what it scans; a ball's size alone cuts nothing). A sort-free pre-pass counts the fullest
    cell (`jaxzms.capacity.cell_capacity_for`), so the run uses a capacity at least that large;
    a run that still flags a cut cell is grown and repeated (`jaxzms.capacity.run_growing`).
    Capacities are powers of two, so each compiles once per cloud size.

    Args:
      points: (N, 3) array-like, metres; NaN / inf rows are invalid.
      radius: rho, metres, > 0.
      valid: optional (N,) bool mask.
      cell_capacity: smallest capacity used.
      impl: the ball walk (`neighbours.WALK_IMPLS`), resolved here, before the jitted call
        (`JAXZMS_WALK` overrides it).

    Returns:
      ZmsReport (NumPy arrays).
    """
    pts = np.asarray(points)
    _check_cloud(pts, valid)
    positive("radius", radius)
    res, info = _exact_ball_run(_jitted_zms(), pts, radius, valid, cell_capacity, "zms",
                                impl=walk_backend(len(pts), impl))
    return ZmsReport(res.shift, res.moment, res.count, usable_rows(pts, valid), float(radius),
                     info.capacities.cell_capacity, info.attempts)


def _exact_ball_run(jitted, pts, radius, valid, smallest: int, what: str, **kwargs):
    """A ball kernel run with a cell capacity from the pre-pass, grown if a cell is cut."""
    def attempt(caps: Capacities) -> RunOutcome:
        out, run_s = timed_call(functools.partial(jitted, valid=valid, cell_capacity=caps.cell_capacity,
                                                  **kwargs), pts, float(radius))
        return RunOutcome(jax.device_get(out), int(reduce_flags(out.flags)), {}, 0.0, run_s)

    first = max(int(smallest), cell_capacity_for(pts, radius, valid=valid))
    return run_growing(attempt, Capacities(cell_capacity=first), what=what)


def _check_cloud(pts: np.ndarray, valid) -> None:
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    if valid is not None and np.shape(valid) != (len(pts),):
        raise ValueError(f"valid must have shape ({len(pts)},), got {np.shape(valid)}")


def normals(points, radius: float, *, valid=None, viewpoint=None, cell_capacity: int = 64,
            impl: str = "auto"):
    """Exact PCA normals over the closed radius ball, in one run (capacity as `zms`): NumPy
    `Normals`.

    Args:
      points: (N, 3) array-like, metres; NaN / inf rows are invalid.
      radius: ball radius, metres, > 0.
      valid: optional (N,) bool mask.
      viewpoint: optional (3,) point to orient the normals towards.
      cell_capacity: smallest capacity used.
      impl: the ball walk, as `zms`'s.
    """
    pts = np.asarray(points)
    _check_cloud(pts, valid)
    positive("radius", radius)
    vp = None if viewpoint is None else np.asarray(viewpoint, np.float32)
    return _exact_ball_run(_jitted_normals(), pts, radius, valid, cell_capacity, "normals", viewpoint=vp,
                           impl=walk_backend(len(pts), impl))[0]


def voxel(points, voxel_size: float, *, valid=None, impl: str = "auto") -> np.ndarray:
    """Voxel-grid downsample on the host: (M, 3) float32 centroids (NumPy); `impl`: the grouping
    (`voxel.VOXEL_IMPLS`), resolved here before the jitted call (`JAXZMS_VOXEL` overrides it)."""
    pts = np.asarray(points)
    _check_cloud(pts, valid)
    positive("voxel_size", voxel_size)  # inside the jitted kernel it is traced: unchecked
    choice = voxel_backend(impl)

    def attempt(caps: Capacities) -> RunOutcome:
        out = jax.device_get(_jitted_voxel()(pts, float(voxel_size), valid=valid, impl=choice))
        return RunOutcome(out, int(out.flags), {})

    res, _ = run_growing(attempt, Capacities(), max_attempts=1, what=f"voxel grid at {voxel_size:g} m")
    return res.points[: int(res.count)]
