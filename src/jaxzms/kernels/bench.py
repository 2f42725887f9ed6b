"""Register each depth view to the known bench plane: the workcell's bench top is z = 0 in
base_link, so the bench a view saw tells how that view's reported pose is tilted and offset.

    depth (V, H, W) + reported poses (V, 4, 4)
      -> deproject, into base_link                                   (kernels.camera)
      -> plane z = a x + b y + c fitted to the points near z = 0: least squares over the
         points within a band of the current plane, the band narrowing over a fixed schedule
         (a trimmed, iteratively reweighted fit; the object above the bench falls out of the
         band, the few points of its walls inside the first bands weigh little)   `fit_bench_plane`
      -> the rigid correction that takes the plane to z = 0: the smallest rotation taking its
         normal to +z, about the camera's centre, then a vertical shift        `bench_correction`
      -> corrected pose = correction @ reported pose                          `align_to_bench`

Only what a plane shows is corrected: tilt (roll and pitch about horizontal axes) and height.
A plane is invariant to x, y translation and yaw about z, so those parts of a view's pose error
are unobservable here and stay as they were. Rotating about the camera's centre (not the
bench's) undoes a pure rotation error of the camera exactly, leaving its x, y unchanged.

Pure JAX on fixed shapes (the schedule is static), vmapped over views; a view with too few
bench points (`min_points`) keeps its pose (the correction is the identity).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxzms.kernels.camera import Intrinsics, deproject_depth, transform_points
from jaxzms.kernels.checks import float32_kernel

__all__ = ["BenchPlane", "DEFAULT_BANDS", "align_to_bench", "bench_correction", "fit_bench_plane"]

DEFAULT_BANDS = (0.012, 0.006, 0.004, 0.003, 0.002, 0.002)
"""Half-widths of the fit's bands, metres, first to last: the first holds a bench that a D435's
pose error (1.5 mm, 0.3 deg per axis, 3 sigma) moves by up to ~8 mm at a view's edge; the last
holds the bench's noise and the 1 mm depth unit at 0.3-0.6 m (sigma well under 1 mm)."""


class BenchPlane(NamedTuple):
    """A fitted plane z = a x + b y + c, base_link (leading axes when vmapped).

    Attributes:
      coeffs: (3,) float32 (a, b, c): slopes (dimensionless) and height at x = y = 0, metres.
      count: () int32 points inside the last band.
      ok: () bool: count >= min_points and the fit was well posed (else coeffs are zero).
    """

    coeffs: jax.Array
    count: jax.Array
    ok: jax.Array


@float32_kernel
def fit_bench_plane(points, valid, *, bands=DEFAULT_BANDS, min_points: int = 500) -> BenchPlane:
    """Least-squares plane of the points near z = 0, refitted over narrowing bands.

    Args:
      points: (N, 3) float32, base_link, metres.
      valid: (N,) bool.
      bands: static half-widths of the vertical residual |z - (a x + b y + c)| a point needs to
        count, metres, one refit per band (the first band is around z = 0).
      min_points: fewer points in a band: no fit (ok False, coeffs zero).

    Returns:
      BenchPlane.
    """
    p = jnp.asarray(points, jnp.float32)
    ok = jnp.asarray(True)
    coeffs = jnp.zeros(3, jnp.float32)
    count = jnp.zeros((), jnp.int32)
    for band in bands:
        resid = p[:, 2] - (p[:, 0] * coeffs[0] + p[:, 1] * coeffs[1] + coeffs[2])
        w = (valid & (jnp.abs(resid) <= band)).astype(jnp.float32)
        n = w.sum()
        count = n.astype(jnp.int32)
        mean = (w[:, None] * p).sum(0) / jnp.maximum(n, 1.0)
        q = (p - mean) * w[:, None]  # centred (float32 sums of ~1e5 points stay well conditioned)
        sxx, syy, sxy = (q[:, 0] ** 2).sum(), (q[:, 1] ** 2).sum(), (q[:, 0] * q[:, 1]).sum()
        sxz, syz = (q[:, 0] * q[:, 2]).sum(), (q[:, 1] * q[:, 2]).sum()
        det = sxx * syy - sxy**2
        posed = (n >= min_points) & (det > 1e-12 * jnp.maximum(sxx * syy, 1e-30))
        dets = jnp.where(posed, det, 1.0)
        a = (syy * sxz - sxy * syz) / dets
        b = (sxx * syz - sxy * sxz) / dets
        c = mean[2] - a * mean[0] - b * mean[1]
        ok = ok & posed
        coeffs = jnp.where(ok, jnp.stack([a, b, c]), 0.0)
    return BenchPlane(coeffs, count, ok)


@float32_kernel
def bench_correction(coeffs, pivot) -> jax.Array:
    """(4, 4) rigid transform of base_link taking the plane z = a x + b y + c to z = 0: the
    smallest rotation taking the plane's upward normal to +z, about `pivot`, then a vertical
    shift (no yaw, no x, y shift of the pivot).

    Args:
      coeffs: (3,) (a, b, c) as `BenchPlane.coeffs`.
      pivot: (3,) metres, base_link (the camera's centre).
    """
    a, b, c = coeffs[0], coeffs[1], coeffs[2]
    n = jnp.stack([-a, -b, jnp.ones_like(a)]) / jnp.sqrt(1.0 + a * a + b * b)
    v = jnp.cross(n, jnp.array([0.0, 0.0, 1.0], jnp.float32))  # axis * sin
    vx = jnp.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    rot = jnp.eye(3, dtype=jnp.float32) + vx + vx @ vx / (1.0 + n[2])  # Rodrigues, n_z > 0
    pivot = jnp.asarray(pivot, jnp.float32)
    # After the rotation the plane is z = z0 with z0 = n . (p0 - pivot) + pivot_z, p0 = (0, 0, c).
    z0 = n[2] * c - n @ pivot + pivot[2]
    shift = pivot - rot @ pivot - jnp.array([0.0, 0.0, 1.0]) * z0
    return jnp.eye(4, dtype=jnp.float32).at[:3, :3].set(rot).at[:3, 3].set(shift)


@float32_kernel
def align_to_bench(depth, poses, intrinsics: Intrinsics, *, depth_min: float = 0.2, depth_max: float = 10.0,
                   bands=DEFAULT_BANDS, min_points: int = 500) -> tuple[jax.Array, BenchPlane]:
    """Each view's pose corrected so that the bench it saw lies at z = 0.

    Args:
      depth: (V, H, W) z-depth, metres (invalid pixels as `deproject_depth`).
      poses: (V, 4, 4) reported optical -> base_link poses.
      intrinsics: of (H, W).
      depth_min, depth_max: as `deproject_depth`.
      bands, min_points: as `fit_bench_plane`.

    Returns:
      (corrected poses (V, 4, 4) float32, each view's BenchPlane fitted under its reported
       pose); a view whose fit is not ok keeps its pose.
    """
    poses = jnp.asarray(poses, jnp.float32)
    pts, valid = deproject_depth(jnp.asarray(depth, jnp.float32), intrinsics, depth_min=depth_min,
                                 depth_max=depth_max)
    pts = transform_points(pts, poses)
    planes = jax.vmap(lambda p, v: fit_bench_plane(p, v, bands=bands, min_points=min_points))(pts, valid)
    fix = jax.vmap(bench_correction)(planes.coeffs, poses[:, :3, 3])
    corrected = jnp.where(planes.ok[:, None, None], fix @ poses, poses)
    return corrected, planes
