"""Host-level helpers around the kernels: NumPy in, NumPy out, capacities chosen for you."""

from __future__ import annotations

import dataclasses
import functools
import warnings

import jax
import numpy as np
from jax.typing import ArrayLike

from jaxzms.cloud.capacity import (
    Capacities,
    RunOutcome,
    cell_capacity_for,
    pad_to_bucket,
    run_growing,
    timed_call,
)
from jaxzms.common.units import warn_implausible
from jaxzms.io.pcd import pack_rgb, unpack_rgb
from jaxzms.kernels.checks import PRECISION_FRACTION, float_dtype, positive
from jaxzms.kernels.neighbours import walk_backend
from jaxzms.kernels.normals import Normals, estimate_normals
from jaxzms.kernels.overflow import Overflow, reduce_flags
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
      attempts: kernel runs it took (1 unless a cell was cut: the pre-pass sizes it). A host
        run grows its capacity until no cell is cut, so every row is exact.

    NumPy out, so not differentiable: for gradients call `jaxzms.zero_moment_shift` with a
    `cell_capacity` chosen outside (`jaxzms.cloud.capacity.cell_capacity_for`), under `jax.grad`.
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


def zms(points: ArrayLike, radius: float, *, valid: ArrayLike | None = None, cell_capacity: int = 64,
        impl: str = "auto", check_units: bool = True) -> ZmsReport:
    """Exact Zero Moment Shift of a cloud, in one kernel run.

    The kernel is exact wherever no grid cell holds more than `cell_capacity` points (cells are
    what it scans; a ball's size alone cuts nothing). A sort-free pre-pass counts the fullest
    cell (`jaxzms.cloud.capacity.cell_capacity_for`), so the run uses a capacity at least that large;
    a run that still flags a cut cell is grown and repeated (`jaxzms.cloud.capacity.run_growing`).
    Capacities are powers of two and the cloud is padded to its size class
    (`jaxzms.cloud.capacity.pad_to_bucket`: N = 4097..6144 all run at 6144 rows), so clouds of
    nearby sizes share one compile.

    Args:
      points: (N, 3) array-like, metres; NaN / inf rows are invalid.
      radius: rho, metres, > 0.
      valid: optional (N,) bool mask.
      cell_capacity: smallest capacity used.
      impl: the ball walk (`neighbours.WALK_IMPLS`), resolved here, before the jitted call
        (`JAXZMS_WALK` chooses under "auto").
      check_units: warn (`jaxzms.common.units.UnitsWarning`) where the cloud or radius looks like
        millimetres (`jaxzms.common.units.implausible`).

    Returns:
      ZmsReport (NumPy arrays).
    """
    pts = np.asarray(points)
    _check_cloud(pts, valid)
    positive("radius", radius)
    if check_units:
        warn_implausible(pts, valid=valid, radius=radius)
    near, offset = recentred(pts, valid, radius)
    padded, use = pad_to_bucket(near, valid=valid)
    res, info = _exact_ball_run(_jitted_zms(), padded, radius, use, cell_capacity, "zms",
                                impl=walk_backend(len(padded), impl))
    _warn_imprecise(res.flags, "zms")
    n = len(pts)
    moment = res.moment[:n] if offset is None else np.where(  # the caller's frame, float64
        use[:n, None], np.asarray(pts, np.float64) + res.shift[:n], 0.0)
    return ZmsReport(res.shift[:n], moment, res.count[:n], use[:n], float(radius),
                     info.capacities.cell_capacity, info.attempts)


def _exact_ball_run(jitted, pts, radius, valid, smallest: int, what: str, **kwargs):
    """A ball kernel run with a cell capacity from the pre-pass, grown if a cell is cut."""
    def attempt(caps: Capacities) -> RunOutcome:
        out, run_s = timed_call(functools.partial(jitted, valid=valid, cell_capacity=caps.cell_capacity,
                                                  **kwargs), pts, float(radius))
        return RunOutcome(jax.device_get(out), int(reduce_flags(out.flags)), {}, 0.0, run_s)

    first = max(int(smallest), cell_capacity_for(pts, radius, valid=valid))
    return run_growing(attempt, Capacities(cell_capacity=first), what=what)


def recentred(pts: np.ndarray, valid, scale: float, *, lattice: float | None = None):
    """(points for a float32 kernel, float64 offset or None): a cloud far from the origin (its
    float32 spacing over `checks.PRECISION_FRACTION` x `scale`, rho or the leaf) moved in float64
    by the centre of its bounding box (rounded to a multiple of `lattice`, the leaf, so that voxel
    cells keep their place), results to be moved back by the offset; a cloud near the origin
    comes back as it is (None), bit for bit as before."""
    use = np.all(np.isfinite(pts), axis=1)
    if valid is not None:
        use &= np.asarray(valid, bool)
    if not use.any() or np.abs(pts[use]).max() * 2.0**-23 <= PRECISION_FRACTION * float(scale):
        return pts, None
    wide = np.asarray(pts, np.float64)
    centre = (wide[use].min(0) + wide[use].max(0)) / 2
    if lattice is not None:
        centre = np.round(centre / lattice) * lattice
    return (wide - centre).astype(np.float32), centre


def _warn_imprecise(flags, what: str) -> None:
    """A warning where a kernel run still set PRECISION (a cloud wider than float32 can hold at
    this rho / leaf, even centred)."""
    if np.any(np.asarray(flags) & int(Overflow.PRECISION)):
        warnings.warn(f"{what}: the cloud spans so far that float32 coordinates, even centred, are "
                      f"spaced more than {PRECISION_FRACTION:g} of the radius / leaf apart: rows are "
                      "flagged PRECISION (not exact); split the cloud", stacklevel=3)


def _check_cloud(pts: np.ndarray, valid) -> None:
    """The kernels' own checks (`checks.points_array`): (N, 3), floating, float32 or wider."""
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    float_dtype("points", pts.dtype)
    if valid is not None and np.shape(valid) != (len(pts),):
        raise ValueError(f"valid must have shape ({len(pts)},), got {np.shape(valid)}")


def normals(points: ArrayLike, radius: float, *, valid: ArrayLike | None = None,
            viewpoint: ArrayLike | None = None, cell_capacity: int = 64, impl: str = "auto",
            check_units: bool = True) -> Normals:
    """Exact PCA normals over the closed radius ball, in one run (capacity as `zms`): NumPy
    `Normals`.

    Args:
      points: (N, 3) array-like, metres; NaN / inf rows are invalid.
      radius: ball radius, metres, > 0.
      valid: optional (N,) bool mask.
      viewpoint: optional (3,) point to orient the normals towards.
      cell_capacity: smallest capacity used.
      impl: the ball walk, as `zms`'s.
      check_units: warn where the cloud or radius looks like millimetres, as `zms`.
    """
    pts = np.asarray(points)
    _check_cloud(pts, valid)
    positive("radius", radius)
    if check_units:
        warn_implausible(pts, valid=valid, radius=radius)
    near, offset = recentred(pts, valid, radius)
    vp = None
    if viewpoint is not None:  # in the frame the kernel sees
        vp = (np.asarray(viewpoint, np.float64) - (0.0 if offset is None else offset)).astype(np.float32)
    padded, use = pad_to_bucket(near, valid=valid)  # nearby sizes share one compile
    res = _exact_ball_run(_jitted_normals(), padded, radius, use, cell_capacity, "normals", viewpoint=vp,
                          impl=walk_backend(len(padded), impl))[0]
    _warn_imprecise(res.flags, "normals")
    return type(res)(*(a[: len(pts)] for a in res))


def voxel(points: ArrayLike, voxel_size: float, *, valid: ArrayLike | None = None,
          features: ArrayLike | None = None, return_index: bool = False, impl: str = "auto",
          check_units: bool = True) -> np.ndarray | tuple[np.ndarray, ...]:
    """Voxel-grid downsample on the host (NumPy), PCL VoxelGrid semantics.

    Args:
      points: (N, 3) array-like, metres; NaN / inf rows are ignored.
      voxel_size: leaf, metres, > 0.
      valid: optional (N,) bool mask.
      features: optional (N, F) per-point attributes, averaged per voxel (as PCL averages every
        field; unpack a packed rgb float first).
      return_index: also return the inverse map.
      impl: the grouping (`voxel.VOXEL_IMPLS`), resolved here before the jitted call
        (`JAXZMS_VOXEL` chooses under "auto").
      check_units: warn where the cloud or voxel size looks like millimetres, as `zms`.

    Returns:
      (M, 3) float32 centroids (float64 for a cloud far from the origin, which runs re-centred:
      `recentred`); with `features` or `return_index`, a tuple (centroids,
      [(M, F) float32 mean features], [(N,) int32 output row of each point's voxel, -1 for
      unused points]) holding what was asked for, in that order.
    """
    pts = np.asarray(points)
    _check_cloud(pts, valid)
    positive("voxel_size", voxel_size)  # inside the jitted kernel it is traced: unchecked
    if check_units:
        warn_implausible(pts, valid=valid, voxel_size=voxel_size)
    near, offset = recentred(pts, valid, voxel_size, lattice=voxel_size)
    padded, use = pad_to_bucket(near, valid=valid)  # nearby sizes share one compile
    n = len(pts)
    if features is not None:
        features = np.asarray(features, np.float32)
        if features.ndim != 2 or len(features) != n:
            raise ValueError(f"features must have shape ({n}, F), got {features.shape}")
        features = np.concatenate([features, np.zeros((len(padded) - n, features.shape[1]), np.float32)])

    choice = voxel_backend(impl)

    def attempt(caps: Capacities) -> RunOutcome:
        out = jax.device_get(_jitted_voxel()(padded, float(voxel_size), valid=use, features=features,
                                             impl=choice))
        return RunOutcome(out, int(out.flags), {})

    res, _ = run_growing(attempt, Capacities(), max_attempts=1, what=f"voxel grid at {voxel_size:g} m")
    _warn_imprecise(res.flags, "voxel")
    m = int(res.count)
    centroids = res.points[:m] if offset is None else res.points[:m] + offset  # float64, caller's frame
    out = (centroids,) + (() if features is None else (res.features[:m],))
    out += (res.index[:n],) if return_index else ()
    return out[0] if len(out) == 1 else out



PACKED_COLOUR_FIELDS = ("rgb", "rgba")
"""PCD fields holding PCL's packed colour: averaged per channel, as PCL's VoxelGrid does."""

LABEL_FIELDS = ("label",)
"""Fields voted, not averaged: a voxel takes its points' most frequent label (PCL's
`AccumulatorLabel`)."""


def voxel_fields(points, voxel_size: float, fields: dict, *, valid=None):
    """`voxel` carrying a cloud file's per-point fields (`jaxzms.io.read_cloud_fields`), as PCL's
    VoxelGrid does: packed rgb / rgba averaged per channel, `LABEL_FIELDS` by majority, every
    other numeric field averaged (as float32).

    Args:
      points: (N, 3) metres; voxel_size: leaf, metres; valid: optional (N,) bool mask.
      fields: {name: (N,) array}.

    Returns:
      ((M, 3) float32 centroids, {name: (M,) array}: packed colours as uint32 bits, labels in
      their own dtype, the rest float32).
    """
    n = len(np.asarray(points))
    columns, layout = [], []
    for name, values in fields.items():
        values = np.asarray(values)
        if values.shape != (n,) or name in LABEL_FIELDS:
            continue
        if name in PACKED_COLOUR_FIELDS:
            columns.append(unpack_rgb(values).astype(np.float32))
            layout.append((name, 3))
        else:
            columns.append(values.astype(np.float32)[:, None])
            layout.append((name, 1))
    feats = np.concatenate(columns, 1) if columns else np.zeros((n, 0), np.float32)
    down, means, index = voxel(points, voxel_size, valid=valid, features=feats, return_index=True)
    out, col = {}, 0
    for name, width in layout:
        block = means[:, col : col + width]
        col += width
        out[name] = pack_rgb(np.clip(np.rint(block), 0, 255)).view(np.uint32) if width == 3 else block[:, 0]
    for name in LABEL_FIELDS:
        if name in fields and np.shape(fields[name]) == (n,):
            out[name] = _majority(np.asarray(fields[name]), index, len(down))
    return down, out


def _majority(labels: np.ndarray, index: np.ndarray, m: int) -> np.ndarray:
    """(m,) the most frequent of `labels` (N,) among the points of each voxel (`index`, -1: none);
    ties to the smallest label."""
    used = index >= 0
    pairs, counts = np.unique(np.stack([index[used], labels[used].astype(np.int64)], 1), axis=0,
                              return_counts=True)
    order = np.lexsort((pairs[:, 1], -counts, pairs[:, 0]))  # by voxel, most frequent, smallest
    first = np.unique(pairs[order, 0], return_index=True)[1]
    out = np.zeros(m, labels.dtype)
    out[pairs[order[first], 0]] = pairs[order[first], 1].astype(labels.dtype)
    return out


__all__ = [
    "LABEL_FIELDS", "PACKED_COLOUR_FIELDS", "ZmsReport", "normals", "recentred", "voxel", "voxel_fields",
    "zms"
]
