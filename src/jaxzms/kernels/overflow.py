"""Why a fixed-capacity kernel could not give the whole answer: causes as bit flags.

As jax-md's neighbour lists do (`jax_md/partition.py`): capacities are static, chosen outside
jit; a kernel that meets more than its capacity holds sets a bit of an int32 `flags` code instead
of truncating silently, and the host (`jaxzms.cloud.capacity.run_growing`) grows the capacity that the
bit names and runs again. Codes of several results combine with `|`.
"""

from __future__ import annotations

import enum

import jax
import jax.numpy as jnp


class Overflow(enum.IntFlag):
    """Causes, one bit each (`flags & Overflow.CELL_CUT`)."""

    NONE = 0
    CELL_CUT = 1 << 0
    """A grid cell around a point held more than `cell_capacity` points: its ball sums were cut
    (inexact). Grow `cell_capacity`."""
    BALL_OVER = 1 << 1
    """A ball held more than `cell_capacity` points. Informational: the sums stay exact unless
    CELL_CUT is set too (the walks scan cells, not balls)."""
    VOXELS_FULL = 1 << 2
    """Occupied voxels did not fit the output capacity (`max_voxels`, a cloud's `max_points`);
    rows past it were dropped. Grow the capacity."""
    INDEX_RANGE = 1 << 3
    """A point's voxel index floor(p / leaf) does not fit int32: the leaf is too small for the
    workspace; those points were dropped. No capacity helps."""
    VIEW_VOXELS_FULL = 1 << 4
    """A view's voxel grid was full (its capacity is the view's pixel count: a bug if seen)."""
    CONTACTS_FULL = 1 << 5
    """A LoCoMo contact neighbourhood held more than `contact_capacity` points. Grow it."""
    INVALID_PARAMETER = 1 << 6
    """A traced leaf / radius was not finite and > 0 (a concrete one raises ValueError up front,
    a traced one cannot): the outputs are NaN. No capacity helps."""
    SURFACE_FULL = 1 << 7
    """A TSDF's zero crossings did not fit its surface capacity (`TsdfConfig.max_points`, the
    cloud pipeline's fusion): part of the fused surface was dropped. Grow that capacity (the
    cloud's own capacities do not help)."""
    PRECISION = 1 << 9
    """A point lies so far from the origin that float32 spaces its coordinates more than
    `checks.PRECISION_FRACTION` of rho (or of the leaf) apart: its ball membership or voxel index
    may differ from float64's. Re-centre the cloud (the host helpers `jaxzms.zms`, `normals`,
    `voxel` do, in float64). No capacity helps."""
    DEGENERATE = 1 << 8
    """A normal's ball holds fewer than 3 points, or points that span no plane (all equal, or on
    one line): its PCA normal is undefined, so the row's normal is zero and not exact (PCL gives
    NaN). No capacity helps."""


INEXACT = Overflow.CELL_CUT | Overflow.VOXELS_FULL | Overflow.INDEX_RANGE | Overflow.VIEW_VOXELS_FULL | \
    Overflow.CONTACTS_FULL | Overflow.INVALID_PARAMETER | Overflow.SURFACE_FULL | Overflow.DEGENERATE | \
    Overflow.PRECISION
"""Bits that mean a result is incomplete (every bit but the informational BALL_OVER)."""


def is_exact(flags) -> jax.Array:
    """Elementwise True where a flag code holds no `INEXACT` bit: the result is the whole answer
    (BALL_OVER alone, informational, still counts as exact). Works on JAX and NumPy codes."""
    return (flags & int(INEXACT)) == 0


def flag(condition, bit: Overflow) -> jax.Array:
    """int32 `bit` where `condition` holds (elementwise), else 0."""
    return jnp.where(condition, jnp.int32(int(bit)), jnp.int32(0))


def reduce_flags(flags: jax.Array, axis=None) -> jax.Array:
    """Bitwise OR of int32 flag codes over `axis` (all axes by default)."""
    flags = jnp.asarray(flags, jnp.int32)
    axes = range(flags.ndim) if axis is None else ((axis,) if isinstance(axis, int) else axis)
    return jax.lax.reduce(flags, jnp.int32(0), jax.lax.bitwise_or, tuple(a % flags.ndim for a in axes))


def names(code: int) -> list[str]:
    """Names of the bits set in a concrete flag code, e.g. ['CELL_CUT', 'VOXELS_FULL']."""
    code = int(code)
    return [f.name for f in Overflow if f and code & f]


__all__ = [
    "INEXACT", "Overflow", "flag", "is_exact", "names", "reduce_flags"
]
