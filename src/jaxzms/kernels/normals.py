"""Surface normals by PCA over the same closed radius ball as the ZMS (hashed cell grid).

For each point X the covariance of chi ∩ B_rho(X) is formed from the ball's first and second
moments about X (one walk of the cell grid, `neighbours.ball_sums(second=True)`); the normal is
the eigenvector of its smallest eigenvalue, as PCL's `NormalEstimation` and Open3D's
`estimate_normals` with a radius search do. The sign of an eigenvector is arbitrary: give a
`viewpoint` to orient every normal towards it (PCL's `flipNormalTowardsViewpoint`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxzms.kernels import neighbours
from jaxzms.kernels._checks import capacity, finite_rows, points_array, positive, valid_mask
from jaxzms.kernels.zms import ZeroMomentShift

MIN_POINTS = 3
"""A ball needs at least this many points (the point included) to define a plane."""


class Normals(NamedTuple):
    """Result of `estimate_normals`, one row per input point.

    Attributes:
      normal: (N, 3) float32 unit normals; zeros where invalid or the ball holds < 3 points.
      curvature: (N,) float32 surface variation lambda_0 / (lambda_0 + lambda_1 + lambda_2)
        (PCL's `curvature`); 0 where the normal is zero.
      count: (N,) int32 points in the ball, the point included.
      overflow: (N,) bool, the ball or a grid cell around the point held more than `max_nn`
        points; where True the row may be inexact.
    """

    normal: jax.Array
    curvature: jax.Array
    count: jax.Array
    overflow: jax.Array


def _covariance(s1, s2, n):
    """(Q, 3, 3) ball covariance from sums of d and of d d^T (6 components) over n points."""
    inv = 1.0 / jnp.maximum(n, 1).astype(jnp.float32)
    m = s1 * inv[:, None]
    e = s2 * inv[:, None]
    xx, yy, zz, xy, xz, yz = (e[:, i] for i in range(6))
    cov = jnp.stack(
        [jnp.stack([xx, xy, xz], -1), jnp.stack([xy, yy, yz], -1), jnp.stack([xz, yz, zz], -1)], -2
    )
    return cov - m[:, :, None] * m[:, None, :]


EIGH_CHUNK = 8192
"""3 x 3 eigensolves per batched call: cuSolver's batched Jacobi rejects very large batches."""


def _eigh_chunked(cov):
    q = cov.shape[0]
    if q <= EIGH_CHUNK:
        return jnp.linalg.eigh(cov)
    pad = (-q) % EIGH_CHUNK
    c = jnp.concatenate([cov, jnp.broadcast_to(jnp.eye(3, dtype=cov.dtype), (pad, 3, 3))])
    w, v = jax.lax.map(jnp.linalg.eigh, c.reshape(-1, EIGH_CHUNK, 3, 3))
    return w.reshape(-1, 3)[:q], v.reshape(-1, 3, 3)[:q]


def estimate_normals(points, radius, *, valid=None, max_nn: int = 64, viewpoint=None) -> Normals:
    """PCA normal of every point over its closed radius ball (membership as `zero_moment_shift`).

    Args:
      points: (N, 3) float, metres; rows with NaN or inf are invalid.
      radius: ball radius, metres, > 0 (may be traced).
      valid: optional (N,) bool mask.
      max_nn: capacity: most points one ball, and one grid cell, may hold.
      viewpoint: optional (3,) point; normals are flipped so that n . (viewpoint - X) >= 0.

    Returns:
      Normals.
    """
    return ball_features(points, radius, valid=valid, max_nn=max_nn, viewpoint=viewpoint)[1]


def ball_features(points, radius, *, valid=None, max_nn: int = 64, viewpoint=None):
    """ZMS and PCA normals over the same closed ball, from one walk of the cell grid.

    Same arguments as `estimate_normals`. Returns (ZeroMomentShift, Normals); the ZMS equals
    `zero_moment_shift(points, radius, ...)` (the same sums in the same order).
    """
    points = points_array("points", points, batch_ok=False)
    positive("radius", radius)
    max_nn = capacity("max_nn", max_nn)
    n = points.shape[0]
    valid = valid_mask("valid", valid, (n,))
    use = finite_rows(points) if valid is None else valid & finite_rows(points)
    if n == 0:
        empty, none = jnp.zeros((0, 3)), jnp.zeros((0,), jnp.int32)
        return (ZeroMomentShift(empty, empty, none, jnp.zeros((0,), bool)),
                Normals(empty, jnp.zeros((0,)), none, jnp.zeros((0,), bool)))
    points = jnp.where(use[:, None], points, 0.0)
    grid = neighbours.build_cell_grid(points, use, radius)
    order = grid.order
    s1, count, truncated, s2 = neighbours.ball_sums(
        grid, points[order], grid.cell[order], radius, max_nn, second=True
    )
    inverse = jnp.zeros((n,), jnp.int32).at[order].set(jnp.arange(n, dtype=jnp.int32))
    s1, s2, count, truncated = s1[inverse], s2[inverse], count[inverse], truncated[inverse]
    shift = jnp.where(use[:, None], s1 / jnp.maximum(count, 1)[:, None], 0.0)
    # Scale to the radius before the eigensolve, so float32 sees O(1) numbers.
    scale = 1.0 / jnp.asarray(radius, jnp.float32)
    cov = _covariance(s1 * scale, s2 * scale**2, count)
    evals, evecs = _eigh_chunked(cov)  # ascending
    normal = evecs[:, :, 0]
    if viewpoint is not None:
        vp = jnp.asarray(viewpoint, jnp.float32).reshape(3)
        flip = jnp.sum(normal * (vp - points), axis=1) < 0
        normal = jnp.where(flip[:, None], -normal, normal)
    ok = use & (count >= MIN_POINTS)
    normal = jnp.where(ok[:, None], normal, 0.0)
    total = jnp.sum(jnp.maximum(evals, 0.0), axis=1)
    curvature = jnp.where(ok & (total > 0), jnp.maximum(evals[:, 0], 0.0) / jnp.where(total > 0, total, 1.0), 0.0)
    count = jnp.where(use, count, 0)
    overflow = use & (truncated | (count > max_nn))
    moment = jnp.where(use[:, None], points + shift, 0.0)
    return (ZeroMomentShift(shift, moment, count, overflow),
            Normals(normal, curvature, count, overflow))
