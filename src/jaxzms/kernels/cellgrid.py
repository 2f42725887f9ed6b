"""The hashed cell grid behind every ball walk: cells, slots, CSR layout.

Space is cut into cubic cells a little larger than the radius, so a ball around a point lies
inside the 3 x 3 x 3 cells around that point's cell. Cells map to slots of a direct-mapped
table of T slots (T a power of two); points are sorted by slot (CSR layout), so each slot's
points are one contiguous run.

The slot of cell (i, j, k) is `(i & 3) | (j & 3) << 2 | (k & 3) << 4 | hash(i >> 2, j >> 2, k >> 2)
<< 6`. Its low six bits differ for any two cells of one 3 x 3 x 3 block, so the 27 cells around a
point always have 27 different slots and no point is visited twice. Cells that share a slot
(hash collisions of far-apart blocks) only add candidates, which the exact distance test
rejects: collisions cost time, never correctness.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxzms.kernels.checks import float32_kernel
from jaxzms.kernels.hashing import hash_components, table_size_for

_EPS32 = float(jnp.finfo(jnp.float32).eps)
# Cells are (1 + margin) * radius: a point at distance <= radius must never land two cells
# away through float32 rounding of floor((p - origin) / cell).
_BASE_MARGIN = 1.0 / 256
OFFSETS = jnp.array(
    [(di, dj, dk) for dk in (-1, 0, 1) for dj in (-1, 0, 1) for di in (-1, 0, 1)], jnp.int32
)  # (27, 3)
SECOND_MOMENT_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
"""Components (a, b) of d d^T summed for second moments, in the order the walks return them."""


class CellGrid(NamedTuple):
    """Points sorted into a hashed cell grid (CSR layout).

    Attributes:
      order: (N,) int32, order[r] is the input index of the r-th point in slot order; invalid
        points come last.
      sorted_points: (N, 3) float32, points[order]; invalid rows hold +inf.
      cell: (N, 3) int32, cell coordinates of each input point (any value where invalid).
      start: (T,) int32, first sorted row of each slot.
      count: (T,) int32, number of points in each slot.
      origin: (3,) float32, the grid's origin (minimum of the valid points).
      cell_size: () float32, cell side, metres.
    """

    order: jax.Array
    sorted_points: jax.Array
    cell: jax.Array
    start: jax.Array
    count: jax.Array
    origin: jax.Array
    cell_size: jax.Array


def cell_slots(cell: jax.Array, table_size: int) -> jax.Array:
    """Slot of each cell (..., 3) int32 in a table of `table_size` >= 64 slots."""
    return slot_of(cell[..., 0], cell[..., 1], cell[..., 2], table_size)


def slot_of(i, j, k, table_size: int) -> jax.Array:
    """`cell_slots` of cells given as three int32 arrays (or scalars): elementwise only."""
    low = (i & 3) | ((j & 3) << 2) | ((k & 3) << 4)
    high = hash_components([i >> 2, j >> 2, k >> 2], table_size // 64)
    return low | (high << 6)


def grid_frame(points: jax.Array, valid: jax.Array, radius) -> tuple[jax.Array, jax.Array]:
    """(origin (3,) float32, cell_size () float32) of the cell grid of the valid points: the
    origin is their minimum (0 where none is valid), the cell side a little above `radius`."""
    big = jnp.float32(jnp.finfo(jnp.float32).max)
    origin = jnp.min(jnp.where(valid[:, None], points, big), axis=0)
    origin = jnp.where(jnp.any(valid), origin, 0.0)
    span = jnp.max(jnp.where(valid[:, None], points - origin, 0.0))
    return origin, cell_side(span, radius)


def cell_side(span, radius) -> jax.Array:
    """() float32: `grid_frame`'s cell side for valid points spanning `span` from the origin."""
    radius = jnp.asarray(radius, jnp.float32)
    # Rounding error of floor((p - o) / cell) grows with span / cell: widen cells to match.
    margin = _BASE_MARGIN + 8.0 * _EPS32 * span / radius
    return radius * (1.0 + margin)


def _cells(points: jax.Array, valid: jax.Array, radius, table_size: int):
    """(cell (N, 3) int32, slot (N,) int32 with table_size where invalid, origin, cell_size)."""
    origin, cell_size = grid_frame(points, valid, radius)
    rel = jnp.where(valid[:, None], points - origin, 0.0)
    cell = jnp.floor(rel / cell_size).astype(jnp.int32)
    slot = jnp.where(valid, cell_slots(cell, table_size), table_size)
    return cell, slot, origin, cell_size


def fullest_cell(points: jax.Array, valid: jax.Array, radius) -> jax.Array:
    """() int32: most points in one slot of the cell grid (no sort): the `cell_capacity` under which
    no cell is truncated."""
    n = points.shape[0]
    table_size = max(64, table_size_for(n))
    _, slot, _, _ = _cells(points, valid, radius, table_size)
    count = jax.ops.segment_sum(jnp.ones((n,), jnp.int32), slot, num_segments=table_size)
    return jnp.max(count, initial=0)


@float32_kernel
def build_cell_grid(points: jax.Array, valid: jax.Array, radius) -> CellGrid:
    """Sort points into cells of side slightly above `radius`.

    Args:
      points: (N, 3) float32, metres.
      valid: (N,) bool; invalid points are never anyone's neighbour.
      radius: search radius, metres (may be traced).
    """
    n = points.shape[0]
    table_size = max(64, table_size_for(n))
    cell, slot, origin, cell_size = _cells(points, valid, radius, table_size)
    order = jnp.argsort(slot).astype(jnp.int32)
    count = jax.ops.segment_sum(jnp.ones((n,), jnp.int32), slot, num_segments=table_size)
    start = jnp.cumsum(count) - count
    sorted_points = jnp.where(valid[order][:, None], points[order], jnp.inf)
    return CellGrid(order, sorted_points, cell, start.astype(jnp.int32), count, origin, cell_size)


def neighbour_cells(grid: CellGrid, cell: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(start, count) of the 27 slots around each cell.

    Args:
      cell: (Q, 3) int32 query cells.

    Returns:
      start, count: (Q, 27) int32.
    """
    slots = cell_slots(cell[:, None, :] + OFFSETS, grid.start.shape[0])
    return grid.start[slots], grid.count[slots]


def inverse_permutation(order: jax.Array) -> jax.Array:
    """(N,) int32 `inverse` with inverse[order[r]] = r: takes rows in `order` back to input order."""
    n = order.shape[0]
    return jnp.zeros((n,), jnp.int32).at[order].set(jnp.arange(n, dtype=jnp.int32))


__all__ = [
    "CellGrid", "OFFSETS", "SECOND_MOMENT_PAIRS", "build_cell_grid", "cell_slots", "fullest_cell",
    "cell_side", "grid_frame", "inverse_permutation", "neighbour_cells", "slot_of"
]
