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
from jax.typing import ArrayLike

from jaxzms.kernels import ball_grad
from jaxzms.kernels.checks import (
    cloud_arguments,
    float32_kernel,
    imprecise_rows,
    renamed_capacity,
    traced_parameter,
)
from jaxzms.kernels.neighbours import WalkImpl
from jaxzms.kernels.overflow import Overflow, is_exact
from jaxzms.kernels.zms import ZeroMomentShift, ball_flags, nan_where

MIN_POINTS = 3
PLANE_RATIO = 1e-5
"""A ball spans a plane where the sum of its covariance's 2 x 2 principal minors (l0 l1 + l0 l2 +
l1 l2, ~ l1 l2) exceeds this fraction of its trace squared (~ l1 / l2 for a thin ball): float32
noise on a true line is ~1e-7, a strip 0.1 mm wide and 8 mm long gives 1.6e-4; below it the row
is DEGENERATE. (Not the closed-form eigenvalues: their arccos loses ~1e-4 of l2 there.)"""


def spans_plane(cov) -> jax.Array:
    """(...,) bool: the (..., 3, 3) covariances whose points span a plane (`PLANE_RATIO`): not
    all equal, not on one line."""
    a = cov
    minors = (a[..., 0, 0] * a[..., 1, 1] - a[..., 0, 1] ** 2
              + a[..., 0, 0] * a[..., 2, 2] - a[..., 0, 2] ** 2
              + a[..., 1, 1] * a[..., 2, 2] - a[..., 1, 2] ** 2)
    trace = a[..., 0, 0] + a[..., 1, 1] + a[..., 2, 2]
    return minors > PLANE_RATIO * trace**2
"""A ball needs at least this many points (the point included) to define a plane."""

_STAND_IN = jnp.diag(jnp.array([1.0, 2.0, 3.0], jnp.float32))


class Normals(NamedTuple):
    """Result of `estimate_normals`, one row per input point.

    Attributes:
      normal: (N, 3) float32 unit normals; zeros where invalid, and where the ball holds < 3
        points or its points span no plane (all equal, collinear): DEGENERATE there, not exact
        (PCL gives NaN).
      curvature: (N,) float32 surface variation lambda_0 / (lambda_0 + lambda_1 + lambda_2)
        (PCL's `curvature`); 0 where the normal is zero.
      count: (N,) int32 points in the ball, the point included.
      overflow: (N,) bool, the ball or a grid cell around the point held more than `cell_capacity`
        points (the ball alone, BALL_OVER, leaves the row exact: ask `exact`).
      flags: (N,) int32 `Overflow` code per row, as `ZeroMomentShift.flags`.
      exact: (property) (N,) bool, the row is the exact PCA normal: no CELL_CUT, no
        INVALID_PARAMETER, no DEGENERATE.

    Derivatives (jax.grad, jax.jvp): normal and curvature are differentiable in the points with
    the balls held fixed, through the ball sums (`jaxzms.kernels.ball_grad`) and
    `sym3_eig_smallest`'s eigen-perturbation rule; not where the smallest eigenvalue is double
    (a line, an isotropic blob) nor at rows with fewer than 3 points (their zero normal is
    constant). The normal's sign is arbitrary without a `viewpoint`: differentiate sign-free
    losses (n . w)^2, or orient by a viewpoint. count, flags: integers; radius: no derivative.
    """

    normal: jax.Array
    curvature: jax.Array
    count: jax.Array
    overflow: jax.Array
    flags: jax.Array

    @property
    def exact(self):
        """(N,) bool: `overflow.is_exact(flags)`, no bit that changes the answer is set (no CELL_CUT, no
        INVALID_PARAMETER): the row equals the brute-force PCA normal. `overflow` is wider: any capacity
        exceeded, BALL_OVER included."""
        return is_exact(self.flags)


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


def _null_vector(a, lam):
    """A unit vector v with (A - lam I) v ~ 0, by the largest cross product of two rows of
    A - lam I ((0, 0, 1) where every cross product vanishes, A a multiple of I)."""
    r = a - lam[..., None, None] * jnp.eye(3, dtype=a.dtype)
    crosses = jnp.stack([jnp.cross(r[..., 0, :], r[..., 1, :]), jnp.cross(r[..., 0, :], r[..., 2, :]),
                         jnp.cross(r[..., 1, :], r[..., 2, :])], axis=-2)  # (..., 3, 3)
    norms = jnp.sum(crosses * crosses, axis=-1)
    best = jnp.argmax(norms, axis=-1)
    v = jnp.take_along_axis(crosses, best[..., None, None], axis=-2)[..., 0, :]
    n = jnp.sqrt(jnp.sum(v * v, axis=-1, keepdims=True))
    fallback = jnp.broadcast_to(jnp.array([0.0, 0.0, 1.0], a.dtype), v.shape)
    return jnp.where(n > 0, v / jnp.where(n > 0, n, 1.0), fallback)


def _eigenvalues(a):
    """Ascending eigenvalues (..., 3) of symmetric 3 x 3 matrices, trigonometric closed form."""
    m = (a[..., 0, 0] + a[..., 1, 1] + a[..., 2, 2]) / 3.0
    b = a - m[..., None, None] * jnp.eye(3, dtype=a.dtype)
    p2 = jnp.sum(b * b, axis=(-2, -1)) / 6.0
    p = jnp.sqrt(p2)
    safe = jnp.where(p > 0, p, 1.0)
    c = b / safe[..., None, None]
    det = (c[..., 0, 0] * (c[..., 1, 1] * c[..., 2, 2] - c[..., 1, 2] * c[..., 2, 1])
           - c[..., 0, 1] * (c[..., 1, 0] * c[..., 2, 2] - c[..., 1, 2] * c[..., 2, 0])
           + c[..., 0, 2] * (c[..., 1, 0] * c[..., 2, 1] - c[..., 1, 1] * c[..., 2, 0]))
    phi = jnp.arccos(jnp.clip(det / 2.0, -1.0, 1.0)) / 3.0
    hi = m + 2.0 * p * jnp.cos(phi)
    lo = m + 2.0 * p * jnp.cos(phi + 2.0 * jnp.pi / 3.0)
    return jnp.stack([lo, 3.0 * m - hi - lo, hi], axis=-1)


@jax.custom_jvp
def sym3_eig_smallest(cov):
    """Eigenvalues (ascending) and the smallest one's unit eigenvector of symmetric 3 x 3
    matrices, in closed form (trigonometric eigenvalues, cross products of the rows of
    A - lambda_0 I): elementwise work only, so it fuses on CPU and GPU (no batched LAPACK or
    cuSolver call, which rejects very large batches on GPU).

    Differentiable (jvp and grad) by first-order eigen-perturbation, not through the closed
    form (whose arccos is singular where the two largest eigenvalues meet, as on every round
    patch of a plane): d lambda_k = v_k^T dA v_k and dv_0 = -(A - lambda_0 I)^+ dA v_0. Well
    conditioned wherever lambda_0 is simple; where lambda_0 = lambda_1 (a line, an isotropic
    blob) the normal has no derivative and the gradient is large or NaN.

    Args:
      cov: (..., 3, 3) symmetric.

    Returns:
      evals (..., 3) ascending, normal (..., 3) unit (any unit vector where A is a multiple of I).
    """
    evals = _eigenvalues(cov)
    return evals, _null_vector(cov, evals[..., 0])


def _inverse3(b):
    """Inverses of (..., 3, 3) matrices by the adjugate (elementwise work)."""
    cof = jnp.stack([jnp.cross(b[..., 1, :], b[..., 2, :]), jnp.cross(b[..., 2, :], b[..., 0, :]),
                     jnp.cross(b[..., 0, :], b[..., 1, :])], axis=-1)  # columns: adjugate
    det = jnp.sum(b[..., 0, :] * cof[..., :, 0], axis=-1)
    return cof / jnp.where(det != 0, det, 1.0)[..., None, None]


@sym3_eig_smallest.defjvp
def _sym3_eig_smallest_jvp(primals, tangents):
    (a,), (da,) = primals, tangents
    evals, v0 = sym3_eig_smallest(a)
    v2 = _null_vector(a, evals[..., 2])

    def form(v):
        return jnp.einsum("...i,...ij,...j->...", v, da, v)

    dl0, dl2 = form(v0), form(v2)
    dl1 = da[..., 0, 0] + da[..., 1, 1] + da[..., 2, 2] - dl0 - dl2
    outer = v0[..., :, None] * v0[..., None, :]
    shifted = a - evals[..., 0, None, None] * jnp.eye(3, dtype=a.dtype) + outer  # invertible
    w = jnp.einsum("...ij,...j->...i", da, v0)
    w = w - jnp.sum(w * v0, -1, keepdims=True) * v0  # the part off v0
    dv0 = -jnp.einsum("...ij,...j->...i", _inverse3(shifted), w)
    return (evals, v0), (jnp.stack([dl0, dl1, dl2], -1), dv0)


@float32_kernel
def estimate_normals(points: ArrayLike, radius: float | ArrayLike, *, valid: ArrayLike | None = None,
                     cell_capacity: int = 64, viewpoint: ArrayLike | None = None,
                     max_nn: int | None = None, impl: WalkImpl = "auto") -> Normals:
    """PCA normal of every point over its closed radius ball (membership as `zero_moment_shift`).

    Args:
      points: (N, 3) float, metres; rows with NaN or inf are invalid.
      radius: ball radius, metres, > 0 (may be traced: a traced radius that is not finite and
        > 0 gives NaN normals and curvatures and INVALID_PARAMETER on every row).
      valid: optional (N,) bool mask.
      cell_capacity: the most points scanned per grid cell, as `zero_moment_shift`'s (not a
        neighbour cap: the ball itself may hold more).
      viewpoint: optional (3,) point; normals are flipped so that n . (viewpoint - X) >= 0.
      max_nn: the old name of `cell_capacity` (deprecated).
      impl: the ball walk (`neighbours.WALK_IMPLS`, static).

    Returns:
      Normals.
    """
    cell_capacity = renamed_capacity(cell_capacity, max_nn)
    return ball_features(points, radius, valid=valid, cell_capacity=cell_capacity, viewpoint=viewpoint,
                         impl=impl)[1]


@float32_kernel
def ball_features(points: ArrayLike, radius: float | ArrayLike, *, valid: ArrayLike | None = None,
                  cell_capacity: int = 64, viewpoint: ArrayLike | None = None,
                  impl: WalkImpl = "auto") -> tuple[ZeroMomentShift, Normals]:
    """ZMS and PCA normals over the same closed ball, from one walk of the cell grid.

    Same arguments as `estimate_normals`. Returns (ZeroMomentShift, Normals); the ZMS equals
    `zero_moment_shift(points, radius, ...)` (the same sums in the same order).
    """
    points, use, cell_capacity = cloud_arguments(points, radius, valid, cell_capacity)
    radius, invalid = traced_parameter(radius)
    if points.shape[0] == 0:
        empty, none = jnp.zeros((0, 3)), jnp.zeros((0,), jnp.int32)
        return (ZeroMomentShift(empty, empty, none, jnp.zeros((0,), bool), none),
                Normals(empty, jnp.zeros((0,)), none, jnp.zeros((0,), bool), none))
    s1, count, truncated, s2 = ball_grad.ball_moments(points, use, radius, cell_capacity, True, impl)
    shift = jnp.where(use[:, None], s1 / jnp.maximum(count, 1)[:, None], 0.0)
    # Scale to the radius before the eigensolve, so float32 sees O(1) numbers.
    scale = jax.lax.stop_gradient(1.0 / jnp.asarray(radius, jnp.float32))  # no derivative in rho
    ok = use & (count >= MIN_POINTS)
    cov = _covariance(s1 * scale, s2 * scale**2, count)
    # no plane: all equal, collinear, or fewer than 3 points in the ball (PCL's NaN normal)
    flat = (ok & ~spans_plane(jax.lax.stop_gradient(cov))) | (use & (count >= 1) & (count < MIN_POINTS))
    ok = ok & ~flat
    # Rows without a plane get a stand-in with distinct eigenvalues: their (discarded) eigensolve
    # then has finite derivatives, which keeps NaN out of the gradient of the whole cloud.
    cov = jnp.where(ok[:, None, None], cov, _STAND_IN)
    evals, normal = sym3_eig_smallest(cov)  # ascending
    if viewpoint is not None:
        vp = jnp.asarray(viewpoint, jnp.float32).reshape(3)
        flip = jnp.sum(normal * (vp - points), axis=1) < 0
        normal = jnp.where(flip[:, None], -normal, normal)
    normal = jnp.where(ok[:, None], normal, 0.0)
    total = jnp.sum(jnp.maximum(evals, 0.0), axis=1)
    lowest = jnp.maximum(evals[:, 0], 0.0)
    curvature = jnp.where(ok & (total > 0), lowest / jnp.where(total > 0, total, 1.0), 0.0)
    count = jnp.where(use, count, 0)
    flags = ball_flags(use, truncated, count, cell_capacity, invalid, imprecise_rows(points, use, radius))
    moment = jnp.where(use[:, None], points + shift, 0.0)
    shift, moment, normal, curvature = nan_where(invalid, shift, moment, normal, curvature)
    bad = (flags & int(Overflow.INVALID_PARAMETER)) != 0  # that flag stands alone
    nflags = flags | jnp.where(flat & ~bad, jnp.int32(int(Overflow.DEGENERATE)), 0)
    return (
        ZeroMomentShift(shift, moment, count, flags != 0, flags),
        Normals(normal, curvature, count, nflags != 0, nflags),
    )


__all__ = [
    "MIN_POINTS", "Normals", "PLANE_RATIO", "ball_features", "estimate_normals", "spans_plane",
    "sym3_eig_smallest"
]
