"""Zero Moment Shift (thesis 2.4, 3.5, Appendix H): n_rho(X) = mean(chi ∩ B_rho(X)) - X."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxzms.kernels import neighbours
from jaxzms.kernels._checks import cloud_arguments


class ZeroMomentShift(NamedTuple):
    """Result of `zero_moment_shift`, one row per input point.

    Attributes:
      shift: (N, 3) float32, metres: n_rho = M0 - X; zeros for invalid points.
      moment: (N, 3) float32, metres: the zero moment M0 (mean of the ball); zeros for invalid.
      count: (N,) int32, points in the closed ball, X itself included; 0 for invalid points.
      overflow: (N,) bool, the ball held more than `max_nn` points or a grid cell around X did;
        where True the row may be inexact, elsewhere it is exact.
    """

    shift: jax.Array
    moment: jax.Array
    count: jax.Array
    overflow: jax.Array


def zero_moment_shift(points, radius, *, valid=None, max_nn: int = 64) -> ZeroMomentShift:
    """ZMS of every point: the shift from the point to the mean of its closed radius ball.

    The ball B_rho(X) = {p : |p - X| <= radius} includes X itself. Membership is tested as
    |p - X|^2 <= radius^2 in float32, as PCL's radius search does: a float64 reference can decide
    differently only for points within ~1e-7 relative of the sphere. Neighbours come from a
    hashed cell grid (`jaxzms.kernels.neighbours`); capacities are static, so this jits and vmaps.

    Args:
      points: (N, 3) float, metres. Rows with NaN or inf are invalid: they get zeros and are
        never in another point's ball.
      radius: rho in metres, > 0 (may be traced, e.g. vmapped over a sweep).
      valid: optional (N,) bool mask; masked points are neither queried nor neighbours.
      max_nn: capacity: the most points scanned per grid cell (side ~ radius). `overflow`
        flags a ball of more than max_nn points or a cut cell; the sums are exact wherever no
        cell around the point holds more than max_nn (`jaxzms.host.first_capacity` gives such
        a max_nn for a whole cloud).

    Returns:
      ZeroMomentShift.
    """
    points, use, max_nn = cloud_arguments(points, radius, valid, max_nn)
    if points.shape[0] == 0:
        empty = jnp.zeros((0, 3), jnp.float32)
        return ZeroMomentShift(empty, empty, jnp.zeros((0,), jnp.int32), jnp.zeros((0,), bool))
    total, count, truncated = neighbours.ball_walk(points, use, radius, max_nn)
    shift = jnp.where(use[:, None], total / jnp.maximum(count, 1)[:, None], 0.0)
    moment = jnp.where(use[:, None], points + shift, 0.0)
    count = jnp.where(use, count, 0)
    overflow = use & (truncated | (count > max_nn))
    return ZeroMomentShift(shift, moment, count, overflow)
