"""Zero Moment Shift (thesis 2.4, 3.5, Appendix H): n_rho(X) = mean(chi ∩ B_rho(X)) - X."""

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
from jaxzms.kernels.overflow import Overflow, flag, is_exact


class ZeroMomentShift(NamedTuple):
    """Result of `zero_moment_shift`, one row per input point.

    Attributes:
      shift: (N, 3) float32, metres: n_rho = M0 - X; zeros for invalid points.
      moment: (N, 3) float32, metres: the zero moment M0 (mean of the ball); zeros for invalid.
      count: (N,) int32, points in the closed ball, X itself included; 0 for invalid points.
      overflow: (N,) bool, `flags` != 0: some capacity was exceeded at the row (BALL_OVER
        alone leaves it exact: ask `exact`).
      flags: (N,) int32 `Overflow` code per row: CELL_CUT (a cell around X held more than
        `cell_capacity` points: the sums were cut), BALL_OVER (the ball did: informational, the
        row is exact without CELL_CUT), INVALID_PARAMETER (every row: a traced radius was not
        finite and > 0; shift and moment are NaN).
      exact: (property) (N,) bool, the row is the exact ZMS: no CELL_CUT, no INVALID_PARAMETER,
        no PRECISION (the point is far enough from the origin that float32 spaces coordinates
        more than `checks.PRECISION_FRACTION` of rho apart: re-centre, as the host helpers do).

    Derivatives (jax.grad, jax.jvp, vmap of both, and their compositions to any order:
    jax.hessian, jvp of grad, jacfwd of jacfwd): shift and moment are differentiable in the
    points with the balls held fixed (`jaxzms.kernels.ball_grad`; exact where `exact`; with the
    balls fixed the shift is linear in the points, so its own second derivatives are zero);
    count and flags are integers; the radius gets no derivative.
    """

    shift: jax.Array
    moment: jax.Array
    count: jax.Array
    overflow: jax.Array
    flags: jax.Array

    @property
    def exact(self):
        """(N,) bool: `overflow.is_exact(flags)`, no bit that changes the answer is set (no CELL_CUT, no
        INVALID_PARAMETER): the row equals the brute-force ZMS. `overflow` is wider: any capacity exceeded,
        BALL_OVER included."""
        return is_exact(self.flags)


def ball_flags(use, truncated, count, cell_capacity: int, invalid=None, imprecise=None) -> jax.Array:
    """(N,) int32 `Overflow` codes of ball-walk rows: CELL_CUT where a cell was cut, BALL_OVER
    where the ball holds more than `cell_capacity` points, PRECISION where `imprecise` (N,) holds
    (`checks.imprecise_rows`); 0 for unused rows; INVALID_PARAMETER alone on every row where
    `invalid` (a () bool from `checks.traced_parameter`, or None) holds (cuts at the stand-in
    radius say nothing of the real one)."""
    flags = jnp.where(
        use, flag(truncated, Overflow.CELL_CUT) | flag(count > cell_capacity, Overflow.BALL_OVER), 0
    )
    if imprecise is not None:
        flags = flags | flag(imprecise, Overflow.PRECISION)
    return flags if invalid is None else jnp.where(invalid, jnp.int32(int(Overflow.INVALID_PARAMETER)), flags)


def nan_where(invalid, *arrays):
    """The arrays, all NaN where `invalid` (a () bool, or None: unchanged) holds."""
    if invalid is None:
        return arrays
    return tuple(jnp.where(invalid, jnp.nan, a) for a in arrays)


@float32_kernel
def zero_moment_shift(
    points: ArrayLike, radius: float | ArrayLike, *, valid: ArrayLike | None = None, cell_capacity: int = 64,
    max_nn: int | None = None, impl: WalkImpl = "auto"
) -> ZeroMomentShift:
    """ZMS of every point: the shift from the point to the mean of its closed radius ball.

    The ball B_rho(X) = {p : |p - X| <= radius} includes X itself. Membership is tested as
    |p - X|^2 <= radius^2 in float32, as PCL's radius search does: a float64 reference can decide
    differently only for points within ~1e-7 relative of the sphere. Neighbours come from a
    hashed cell grid (`jaxzms.kernels.neighbours`); capacities are static, so this jits and vmaps.

    Args:
      points: (N, 3) float, metres. Rows with NaN or inf are invalid: they get zeros and are
        never in another point's ball.
      radius: rho in metres, > 0 (may be traced, e.g. vmapped over a sweep: a traced radius
        that is not finite and > 0 gives NaN shifts and INVALID_PARAMETER on every row; a
        concrete one raises ValueError).
      valid: optional (N,) bool mask; masked points are neither queried nor neighbours.
      cell_capacity: the most points scanned per grid cell (cells have a side of ~ radius; not
        a neighbour cap as Open3D's `max_nn`: a ball may hold up to 27 cells' worth). The sums
        are exact wherever no cell around the point holds more (`flags` has CELL_CUT where one
        did); `jaxzms.cloud.capacity.cell_capacity_for` gives one that suffices for a whole cloud.
      max_nn: the old name of `cell_capacity` (deprecated).
      impl: the ball walk (`neighbours.WALK_IMPLS`; static: "auto" picks by device and size;
        "warp_sorted" scans whole cells, so its rows are exact whatever `cell_capacity`, which
        then only sets BALL_OVER).

    Returns:
      ZeroMomentShift.
    """
    cell_capacity = renamed_capacity(cell_capacity, max_nn)
    points, use, cell_capacity = cloud_arguments(points, radius, valid, cell_capacity)
    radius, invalid = traced_parameter(radius)
    if points.shape[0] == 0:
        empty = jnp.zeros((0, 3), jnp.float32)
        none = jnp.zeros((0,), jnp.int32)
        return ZeroMomentShift(empty, empty, none, jnp.zeros((0,), bool), none)
    total, count, truncated = ball_grad.ball_moments(points, use, radius, cell_capacity, False, impl)
    shift = jnp.where(use[:, None], total / jnp.maximum(count, 1)[:, None], 0.0)
    moment = jnp.where(use[:, None], points + shift, 0.0)
    shift, moment = nan_where(invalid, shift, moment)
    count = jnp.where(use, count, 0)
    flags = ball_flags(use, truncated, count, cell_capacity, invalid, imprecise_rows(points, use, radius))
    return ZeroMomentShift(shift, moment, count, flags != 0, flags)


__all__ = [
    "ZeroMomentShift", "ball_flags", "nan_where", "zero_moment_shift"
]
