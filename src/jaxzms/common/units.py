"""Unit and frame checks: a cloud or a parameter whose size suggests millimetres or another frame."""

from __future__ import annotations

import warnings

import numpy as np


class UnitsWarning(UserWarning):
    """A cloud or parameter whose size suggests other units or another frame than jaxzms's
    (metres; z up with the bench top at `bench_z` for grasping)."""


MAX_EXTENT_M = 20.0
"""A cloud wider than this (metres) is taken for one in millimetres: a tabletop workcell spans
~2 m, a soda can in millimetres 122 'm'."""

BELOW_BENCH_M = 0.005
"""Points further than this below the bench top count as below the bench."""


def implausible(points, *, valid=None, radius=None, voxel_size=None, bench_z=None) -> list[str]:
    """What looks wrong with a cloud's units or frame (empty if nothing), each naming the likely
    cause: wider than `MAX_EXTENT_M` (millimetres?), a radius or voxel larger than the cloud
    (every ball or voxel holds it all), or most of it below the bench top `bench_z`.

    Args:
      points: (N, 3) array-like, metres; NaN / inf rows and rows off `valid` are ignored.
      radius, voxel_size, bench_z: optional values to check against the cloud, metres.
    """
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    use = np.all(np.isfinite(pts), axis=1)
    if valid is not None:
        use &= np.asarray(valid, bool).reshape(-1)
    pts = pts[use]
    if len(pts) < 2:
        return []
    extent = float(np.max(pts.max(0) - pts.min(0)))
    found = []
    if extent > MAX_EXTENT_M:
        found.append(f"the cloud spans {extent:.4g} m, more than a workcell: jaxzms works in metres; "
                     "is it in millimetres? (scale it by 0.001)")
    for name, value, what in (("radius", radius, "ball"), ("voxel_size", voxel_size, "voxel")):
        if value is not None and 0 < extent < float(value):
            found.append(f"{name} {float(value):g} m is larger than the cloud ({extent:.4g} m across): "
                         f"every {what} holds the whole cloud; is {name} in millimetres, or the cloud "
                         "in other units?")
    if bench_z is not None:
        below = float(np.mean(pts[:, 2] < bench_z - BELOW_BENCH_M))
        if below > 0.5:
            found.append(f"{below:.0%} of the cloud lies below the bench top (z < {bench_z:g} m): grasp "
                         "ranking wants the cloud in a frame with z up and the bench top at z = bench_z "
                         "(base_link for jaxzms scans); is it in the camera frame, or z down?")
    return found


def warn_implausible(points, *, stacklevel: int = 3, **checks) -> None:
    """`warnings.warn` (`UnitsWarning`) each finding of `implausible(points, **checks)`."""
    for text in implausible(points, **checks):
        warnings.warn(text, UnitsWarning, stacklevel=stacklevel)


__all__ = ["BELOW_BENCH_M", "MAX_EXTENT_M", "UnitsWarning", "implausible", "warn_implausible"]
