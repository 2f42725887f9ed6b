"""Fixed-radius neighbours through a hashed cell grid, exact and without N x N work.

Space is cut into cubic cells a little larger than the radius, so a ball around a point lies
inside the 3 x 3 x 3 cells around that point's cell. Cells map to slots of a direct-mapped
table of T slots (T a power of two); points are sorted by slot (CSR layout), so each slot's
points are one contiguous run.

The slot of cell (i, j, k) is `(i & 3) | (j & 3) << 2 | (k & 3) << 4 | hash(i >> 2, j >> 2, k >> 2)
<< 6`. Its low six bits differ for any two cells of one 3 x 3 x 3 block, so the 27 cells around a
point always have 27 different slots and no point is visited twice. Cells that share a slot
(hash collisions of far-apart blocks) only add candidates, which the exact distance test
rejects: collisions cost time, never correctness.

Points are scanned in blocks of slots per cell; the scan stops at the fullest cell that any
query meets (a data-dependent trip count, so the work fits the cloud) and at most at `max_nn`
points per cell.
"""

from __future__ import annotations

import functools
import os
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxzms.kernels.hashing import hash_components, table_size_for

_EPS32 = float(jnp.finfo(jnp.float32).eps)
# Cells are (1 + margin) * radius: a point at distance <= radius must never land two cells
# away through float32 rounding of floor((p - origin) / cell).
_BASE_MARGIN = 1.0 / 256
_OFFSETS = jnp.array(
    [(di, dj, dk) for dk in (-1, 0, 1) for dj in (-1, 0, 1) for di in (-1, 0, 1)], jnp.int32
)  # (27, 3)
SCAN_BLOCK = 4
"""Points of a cell scanned per query in one step of the candidate loop."""
_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))  # second-moment components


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


def _cells(points: jax.Array, valid: jax.Array, radius, table_size: int):
    """(cell (N, 3) int32, slot (N,) int32 with table_size where invalid, origin, cell_size)."""
    big = jnp.float32(jnp.finfo(jnp.float32).max)
    origin = jnp.min(jnp.where(valid[:, None], points, big), axis=0)
    origin = jnp.where(jnp.any(valid), origin, 0.0)
    span = jnp.max(jnp.where(valid[:, None], points - origin, 0.0))
    radius = jnp.asarray(radius, jnp.float32)
    # Rounding error of floor((p - o) / cell) grows with span / cell: widen cells to match.
    margin = _BASE_MARGIN + 8.0 * _EPS32 * span / radius
    cell_size = radius * (1.0 + margin)
    rel = jnp.where(valid[:, None], points - origin, 0.0)
    cell = jnp.floor(rel / cell_size).astype(jnp.int32)
    slot = jnp.where(valid, cell_slots(cell, table_size), table_size)
    return cell, slot, origin, cell_size


def fullest_cell(points: jax.Array, valid: jax.Array, radius) -> jax.Array:
    """() int32: most points in one slot of the cell grid (no sort): the `max_nn` under which
    no cell is truncated."""
    n = points.shape[0]
    table_size = max(64, table_size_for(n))
    _, slot, _, _ = _cells(points, valid, radius, table_size)
    count = jax.ops.segment_sum(jnp.ones((n,), jnp.int32), slot, num_segments=table_size)
    return jnp.max(count, initial=0)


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
    slots = cell_slots(cell[:, None, :] + _OFFSETS, grid.start.shape[0])
    return grid.start[slots], grid.count[slots]


def default_chunk(num_queries: int, max_nn: int = 64) -> int:
    """Queries per chunk: on CPU small, so temporaries stay in cache, and smaller still for
    big cells, where walk lengths vary more and a chunk runs as long as its longest walk
    (measured on 2 cores: 1 M points at max_nn 64, 8192 beats 2048 by 5 %; 26 k points at
    max_nn 128, 2048 beats 8192 by 30 %); all at once elsewhere."""
    if jax.default_backend() == "cpu":
        return min(num_queries, 8192 if max_nn <= 64 else 2048)
    return num_queries


def ball_sums(
    grid: CellGrid,
    queries: jax.Array,
    query_cell: jax.Array,
    radius,
    max_nn: int,
    *,
    chunk: int | None = None,
    second: bool = False,
) -> tuple[jax.Array, ...]:
    """Sum of (p - q) and number of points p with |p - q| <= radius, for each query q.

    Each query walks its own non-empty cells, `SCAN_BLOCK` points per step, so its work tracks
    its own candidate count; a chunk of queries stops when its longest walk ends.

    Args:
      grid: from `build_cell_grid`.
      queries: (Q, 3) float32.
      query_cell: (Q, 3) int32 cells of the queries in `grid`.
      radius: metres.
      max_nn: most points scanned per cell.
      chunk: queries scanned together (static); default `default_chunk(Q)`.
      second: also sum the second moments (static), for covariances (normals).

    Returns:
      sum: (Q, 3) float32, sum of p - q over the ball.
      count: (Q,) int32.
      truncated: (Q,) bool, some cell around q held more than `max_nn` points (not all scanned).
      outer: only if `second`: (Q, 6) float32, sums of d_x d_x, d_y d_y, d_z d_z, d_x d_y,
        d_x d_z, d_y d_z with d = p - q.
    """
    q = queries.shape[0]
    chunk = default_chunk(q, max_nn) if chunk is None else max(1, min(chunk, q))
    start, count = neighbour_cells(grid, query_cell)
    truncated = jnp.any(count > max_nn, axis=1)
    count = jnp.minimum(count, max_nn)
    # next_cell[:, k]: the first non-empty cell at or after k (27: none), appended sentinel.
    ranks = jnp.where(count > 0, jnp.arange(27, dtype=jnp.int32), 27)
    next_cell = jax.lax.cummin(ranks, axis=1, reverse=True)
    next_cell = jnp.pad(next_cell, ((0, 0), (0, 1)), constant_values=27)
    start = jnp.pad(start, ((0, 0), (0, 1)))
    count = jnp.pad(count, ((0, 0), (0, 1)))
    r2 = jnp.asarray(radius, jnp.float32) ** 2
    n = grid.sorted_points.shape[0]
    lanes = jnp.arange(SCAN_BLOCK, dtype=jnp.int32)

    def scan_chunk(args):
        x, first, size, nxt = args  # (C, 3), (C, 28), (C, 28), (C, 28)
        rows = jnp.arange(x.shape[0])

        def body(state):
            k, off, acc, cnt, acc2 = state
            first_k, size_k = first[rows, k], size[rows, k]
            offset = off[:, None] + lanes  # (C, B)
            p = grid.sorted_points[jnp.minimum(first_k[:, None] + offset, n - 1)]
            d = p - x[:, None, :]
            inside = (offset < size_k[:, None]) & (jnp.sum(d * d, axis=-1) <= r2)
            acc = acc + jnp.sum(jnp.where(inside[..., None], d, 0.0), axis=1)
            cnt = cnt + jnp.sum(inside, axis=1, dtype=jnp.int32)
            if second:
                dd = jnp.stack([d[..., i] * d[..., j] for i, j in _PAIRS], axis=-1)
                acc2 = acc2 + jnp.sum(jnp.where(inside[..., None], dd, 0.0), axis=1)
            off = off + SCAN_BLOCK
            done = off >= size_k
            k = jnp.where(done, nxt[rows, jnp.minimum(k + 1, 27)], k)
            off = jnp.where(done, 0, off)
            return k, off, acc, cnt, acc2

        init = (
            nxt[:, 0],
            jnp.zeros(x.shape[:1], jnp.int32),
            jnp.zeros(x.shape, jnp.float32),
            jnp.zeros(x.shape[:1], jnp.int32),
            jnp.zeros((x.shape[0], 6 if second else 0), jnp.float32),
        )
        _, _, acc, cnt, acc2 = jax.lax.while_loop(lambda st: jnp.any(st[0] < 27), body, init)
        return acc, cnt, acc2

    pad = (-q) % chunk

    def split(a, fill=0):
        a = jnp.pad(a, [(0, pad)] + [(0, 0)] * (a.ndim - 1), constant_values=fill)
        return a.reshape(-1, chunk, *a.shape[1:])

    acc, cnt, acc2 = jax.lax.map(
        scan_chunk, (split(queries), split(start), split(count), split(next_cell, 27))
    )
    acc = acc.reshape(-1, 3)[:q]
    cnt = cnt.reshape(-1)[:q]
    if second:
        return acc, cnt, truncated, acc2.reshape(-1, 6)[:q]
    return acc, cnt, truncated


WALK_ENV = "JAXZMS_WALK"
"""Environment variable choosing the ball walk: `xla` (`ball_sums`, per query), `blocked` (the
cell-blocked walk of `jaxzms.kernels.fused_walk` under `lax.map`), `fused` (the same as one
Pallas kernel; GPU, else interpreted) or `auto` (default, see `walk_backend`)."""

CPU_BLOCKED_MAX_POINTS = 65536
"""On CPU `auto` takes the blocked walk up to this many points: its working set (sorted cloud
and slot table, ~1 MB) then stays in the core's cache, and it beats the per-query walk (2-core
dev CPU, 40 k points: 1.6x at rho 4 mm, 5.5x at 8 mm, 9x at 16 mm with second moments; see
BENCHMARKS.md); above it its serial tile loads miss cache (1 M points at 4 mm: 4x slower)."""


def walk_backend(num_points: int = 0) -> str:
    """`xla`, `blocked` or `fused`: the ball walk that `ball_walk` runs here for a cloud of
    `num_points` rows (see `WALK_ENV`); `auto` means fused on GPU (H100, 1 M points at rho
    8 mm: 4.4 ms against the per-query walk's 61 ms) where Pallas's Triton backend imports, else
    xla; on CPU blocked up to `CPU_BLOCKED_MAX_POINTS` points, xla above."""
    choice = os.environ.get(WALK_ENV, "auto").lower()
    if choice not in ("auto", "xla", "blocked", "fused"):
        raise ValueError(f"{WALK_ENV}={choice!r}: expected auto, xla, blocked or fused")
    if choice != "auto":
        return choice
    if jax.default_backend() == "gpu":
        return "fused" if _pallas_triton_available() else "xla"
    if jax.default_backend() != "cpu":
        return "xla"
    return "blocked" if num_points <= CPU_BLOCKED_MAX_POINTS else "xla"


@functools.cache
def _pallas_triton_available() -> bool:
    try:  # deprecated in jax 0.11 (Mosaic GPU is its successor): fall back once it is gone
        from jax.experimental.pallas import triton
    except ImportError:
        return False
    return hasattr(triton, "CompilerParams")  # what fused_walk uses of it


def ball_walk(points: jax.Array, use: jax.Array, radius, max_nn: int, *, second: bool = False):
    """`ball_sums` of every point over its own closed ball, back in input order.

    On GPU this runs as one fused Pallas kernel of the cell-blocked walk
    (`jaxzms.kernels.fused_walk`); on CPU as the same blocked walk under `lax.map` for small
    clouds and as `ball_sums` (per query) for large ones. Same results; `walk_backend` says
    which.

    Args:
      points: (N, 3) float32 with unused rows set to anything finite; use: (N,) bool.

    Returns:
      sum (N, 3), count (N,), truncated (N,)[, outer (N, 6) if `second`], as `ball_sums`;
      rows where `use` is False hold anything.
    """
    backend = walk_backend(points.shape[0])
    if backend != "xla":
        from jaxzms.kernels import fused_walk

        if backend == "blocked":
            return fused_walk.blocked_ball_walk(points, use, radius, max_nn, second=second)
        return fused_walk.fused_ball_walk(
            points, use, radius, max_nn, second=second, interpret=jax.default_backend() != "gpu"
        )
    return xla_ball_walk(points, use, radius, max_nn, second=second)


def inverse_permutation(order: jax.Array) -> jax.Array:
    """(N,) int32 `inverse` with inverse[order[r]] = r: takes rows in `order` back to input order."""
    n = order.shape[0]
    return jnp.zeros((n,), jnp.int32).at[order].set(jnp.arange(n, dtype=jnp.int32))


def xla_ball_walk(points: jax.Array, use: jax.Array, radius, max_nn: int, *, second: bool = False):
    """`ball_walk` through XLA ops (`ball_sums` over the sorted cloud), on any backend."""
    grid = build_cell_grid(points, use, radius)
    # Query in slot order: consecutive queries share cells, so gathers hit cache.
    order = grid.order
    out = ball_sums(grid, points[order], grid.cell[order], radius, max_nn, second=second)
    inverse = inverse_permutation(order)
    return tuple(o[inverse] for o in out)
