"""An exact ball walk with no cell capacity: the points counting-sorted by cell, each query
walking the contiguous runs of the cells its ball can reach (Warp kernels called from JAX).

Grid. The cells are `cellgrid`'s (origin at the valid points' minimum, side radius * (1 +
margin)). A cell's key is its index in the dense grid over the cloud's bounding box,
i + nx (j + ny k), where that box holds at most `table_size_for(N)` (>= 2 N) cells; a cloud
whose box holds more (far-apart parts, a radius far below the point spacing) falls back to
`cellgrid.slot_of`'s hashed slots in a table of that size, where colliding cells only add
candidates that the distance test rejects. The choice is made on the device (no host round
trip): the same jitted call serves both.

Sort. `count_cells` (one thread per point) computes each point's key and takes its rank within
the cell from an atomic add on the cell's count; an exclusive cumulative sum gives each key's
first row, `start[key]` (the invalid points, key T, come last); `scatter` writes each point to
row start[key] + rank. Key `s`'s points are rows start[s] .. start[s + 1], however many: no
`cell_capacity`, every row exact (`truncated` is always False). On a GPU the atomics rank the
points of a cell in any order, so the float32 sums can differ in their last bits from run to
run (counts never do); `sort="stable"` ranks them by XLA's stable argsort of the keys instead
(deterministic: an XLA sort and gather in place of the scatter kernel).

Walk. One thread per row of the sorted cloud, so consecutive threads are neighbours in space and
share the runs they read; each writes its sums straight to its input row. Of the 3 x 3 x 3 cells
around the query it visits only those whose box lies within the radius (the `gap` test of
`warp_walk`, with the same slack for the grid's rounding), row by row: the reachable cells of a
row (dj, dk) have consecutive keys in the dense grid, so the row is one run
[start[first], start[last + 1]) -- at most 9 runs and 18 reads of `start` per query, against 27
slots' counts and starts in `warp_walk`. (In the hashed layout a row is one run within a
4 x 4 x 4 block of slots and one run per cell across a block's edge.) Points are read as one
float4 each. Membership is |p - q|^2 <= r^2 in float32, summed as `ball_sums` does.

`sorted_ball_walk` has `neighbours.ball_walk`'s results; `sorted_value_walk` the value walks of
`ball_grad` (the three terms of the ZMS and normals derivatives), over the same balls. It runs
under `jax.jit` and `jax.vmap` (Warp folds the mapped axis into the launch's first dimension),
on GPU and on Warp's CPU backend. warp-lang is the optional `warp` extra.
"""

# ruff: noqa: UP018 (Warp kernels: float(0.0) and int(0) declare mutable loop variables)
# No `from __future__ import annotations`: Warp evaluates the kernels' annotations itself.

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxzms.kernels.cellgrid import cell_side, grid_frame
from jaxzms.kernels.checks import float32_kernel
from jaxzms.kernels.warp_sorted_variants import (
    Variant,
    lanes,
    lean_sort_kernels,
    table_size,
    variant_walk_kernel,
)
from jaxzms.kernels.warp_walk import available, grid_functions

SORTS = ("counting", "stable")
"""How `build_sorted_cells` ranks points within a cell: `counting` by Warp atomics (two light
kernels; on a GPU the order within a cell varies between runs), `stable` by XLA's stable argsort
of the cell keys (deterministic)."""

VALUE_TERMS = {"first": (0, 3), "tangent": (1, 9), "transpose": (2, 3)}
"""`sorted_value_walk`'s terms, name -> (code, outputs), as `ball_grad`'s `first_term`,
`tangent_term` and `transpose_term`: v; v and v d^T + d v^T; G1 - M d (v = (G1, G2))."""

VALUE_WIDTH = 9
"""Columns of the values and sums of the value walk (every term fits in nine)."""

MAX_EXTENT = float(2**30)
"""Cells per axis beyond which the grid's extent is clamped (int32 keys; the dense layout
is long gone there, the hashed one needs only non-negative cells)."""


class SortedCells(NamedTuple):
    """A cloud counting-sorted by cell (`build_sorted_cells`).

    Attributes:
      order: (N,) int32, order[r] is the input row of sorted row r; invalid rows come last.
      sorted_points: (N, 4) float32, (x, y, z, 0) of the points in sorted order; +inf where invalid.
      start: (T + 1,) int32, first sorted row of each key; key T's (the invalid points', last)
        is the number of valid points, so key s < T has rows start[s] .. start[s + 1].
      frame: (6,) float32, origin (3), cell side, squared radius, slack of the gap test.
      extent: (4,) int32, cells along x, y, z (a bound: the box's cells plus one), then 1 where
        the keys are dense cell indices, 0 where they are hashed slots.
    """

    order: jax.Array
    sorted_points: jax.Array
    start: jax.Array
    frame: jax.Array
    extent: jax.Array


@functools.cache
def _functions():
    """The Warp functions shared by the kernels: a point's cell, a cell's key, a row's runs."""
    import warp as wp

    slot, gap = grid_functions()  # also initialises Warp
    vec6i = wp.types.vector(length=6, dtype=wp.int32)

    @wp.func
    def cell_of(p: wp.vec3, frame: wp.array2d(dtype=float), b: int) -> wp.vec3i:
        # cellgrid's floor((p - origin) / cell); p >= origin for every valid point.
        size = frame[b, 3]
        return wp.vec3i(int(wp.floor((p[0] - frame[b, 0]) / size)),
                        int(wp.floor((p[1] - frame[b, 1]) / size)),
                        int(wp.floor((p[2] - frame[b, 2]) / size)))

    @wp.func
    def key_of(i: int, j: int, k: int, extent: wp.array2d(dtype=int), b: int, table: int) -> int:
        if extent[b, 3] != 0:
            return i + extent[b, 0] * (j + extent[b, 1] * k)
        return slot(i, j, k, table)  # cellgrid.slot_of, as the slot walk hashes

    @wp.func
    def row_runs(c: wp.vec3i, q: wp.vec3, u: int, frame: wp.array2d(dtype=float),
                 extent: wp.array2d(dtype=int), start: wp.array2d(dtype=int), b: int, table: int) -> vec6i:
        # The sorted rows [runs[2w], runs[2w + 1]) of the reachable cells of row u = (dj, dk)
        # of the 3 x 3 x 3 block around cell c; empty runs are (0, 0).
        runs = vec6i(0, 0, 0, 0, 0, 0)
        j = c[1] + u % 3 - 1
        k = c[2] + u / 3 - 1
        if j < 0 or j >= extent[b, 1] or k < 0 or k >= extent[b, 2]:
            return runs
        size, r2, slack = frame[b, 3], frame[b, 4], frame[b, 5]
        gy = gap(q[1], frame[b, 1] + float(c[1]) * size, size, u % 3 - 1, slack)
        gz = gap(q[2], frame[b, 2] + float(c[2]) * size, size, u / 3 - 1, slack)
        g = gy * gy + gz * gz
        if g > r2:
            return runs
        lx = frame[b, 0] + float(c[0]) * size
        lo, hi = c[0], c[0]
        gx = gap(q[0], lx, size, -1, slack)
        if c[0] > 0 and gx * gx + g <= r2:
            lo = c[0] - 1
        gx = gap(q[0], lx, size, 1, slack)
        if c[0] + 1 < extent[b, 0] and gx * gx + g <= r2:
            hi = c[0] + 1
        first = key_of(lo, j, k, extent, b, table)
        last = key_of(hi, j, k, extent, b, table)
        if last - first == hi - lo:  # consecutive keys (always where dense): one run
            runs[0] = start[b, first]
            runs[1] = start[b, last + 1]
        else:  # hashed slots across a 4^3 block's edge (2 or 3 cells): one run per cell
            # (constant indices only: a dynamic one would put `runs` in local memory on a GPU)
            runs[0] = start[b, first]
            runs[1] = start[b, first + 1]
            s = key_of(lo + 1, j, k, extent, b, table)
            runs[2] = start[b, s]
            runs[3] = start[b, s + 1]
            if hi - lo == 2:
                runs[4] = start[b, last]
                runs[5] = start[b, last + 1]
        return runs

    return cell_of, key_of, row_runs


def _sort_kernels(cell_of, key_of):
    """The two kernels of the counting sort: keys and ranks, then the scatter to sorted rows."""
    import warp as wp

    @wp.kernel(enable_backward=False)
    def count_cells(points: wp.array2d(dtype=wp.vec3), frame: wp.array2d(dtype=float),
                    extent: wp.array2d(dtype=int), table: int, count: wp.array2d(dtype=int),
                    key: wp.array2d(dtype=int), rank: wp.array2d(dtype=int)):
        b, i = wp.tid()
        p = points[b, i]
        s = table  # the invalid points' key
        if wp.isfinite(p[0]) and wp.isfinite(p[1]) and wp.isfinite(p[2]):
            c = cell_of(p, frame, b)
            s = key_of(c[0], c[1], c[2], extent, b, table)
        key[b, i] = s
        rank[b, i] = wp.atomic_add(count, b, s, 1)

    @wp.kernel(enable_backward=False)
    def scatter(points: wp.array2d(dtype=wp.vec3), key: wp.array2d(dtype=int), rank: wp.array2d(dtype=int),
                start: wp.array2d(dtype=int), sorted_points: wp.array2d(dtype=wp.vec4),
                order: wp.array2d(dtype=int)):
        b, i = wp.tid()
        r = start[b, key[b, i]] + rank[b, i]
        p = points[b, i]  # +inf where invalid
        sorted_points[b, r] = wp.vec4(p[0], p[1], p[2], 0.0)
        order[b, r] = i

    return count_cells, scatter


def _walk_kernel(cell_of, row_runs, second: bool):
    """The ball walk, with the second moments or without (a separate kernel: no registers or
    branches for them where they are not asked for)."""
    import warp as wp

    vec6 = wp.types.vector(length=6, dtype=float)

    def walk(sp: wp.array2d(dtype=wp.vec4), order: wp.array2d(dtype=int), start: wp.array2d(dtype=int),
             frame: wp.array2d(dtype=float), extent: wp.array2d(dtype=int), table: int,
             total: wp.array2d(dtype=wp.vec3), cnt: wp.array2d(dtype=int), outer: wp.array2d(dtype=vec6)):
        b, r = wp.tid()
        q4 = sp[b, r]
        q = wp.vec3(q4[0], q4[1], q4[2])
        r2 = frame[b, 4]
        acc = wp.vec3(0.0, 0.0, 0.0)
        m = vec6(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        n = int(0)
        if wp.isfinite(q[0]):
            c = cell_of(q, frame, b)
            for u in range(9):
                runs = row_runs(c, q, u, frame, extent, start, b, table)
                for w in range(3):
                    for t in range(runs[2 * w], runs[2 * w + 1]):
                        p = sp[b, t]
                        dx = p[0] - q[0]
                        dy = p[1] - q[1]
                        dz = p[2] - q[2]
                        if dx * dx + dy * dy + dz * dz <= r2:
                            acc += wp.vec3(dx, dy, dz)
                            n += 1
                            if wp.static(second):
                                m += vec6(dx * dx, dy * dy, dz * dz, dx * dy, dx * dz, dy * dz)
        out = order[b, r]
        total[b, out] = acc
        cnt[b, out] = n
        if wp.static(second):
            outer[b, out] = m

    return wp.kernel(walk, name=f"sorted_walk_{int(second)}", enable_backward=False)


def _value_kernel(cell_of, row_runs):
    """The value walk of `sorted_value_walk` (the term is a launch argument)."""
    import warp as wp

    vec9 = wp.types.vector(length=VALUE_WIDTH, dtype=float)

    @wp.func
    def value_term(v: vec9, d: wp.vec3, term: int) -> vec9:
        # ball_grad's first_term (v), tangent_term (v, v d^T + d v^T in SECOND_MOMENT_PAIRS
        # order) and transpose_term (G1 - M d, v = (G1, G2), M_aa = 2 G_aa, M_ab = G_ab).
        t = vec9()
        if term == 2:
            t[0] = v[0] - (2.0 * v[3] * d[0] + v[6] * d[1] + v[7] * d[2])
            t[1] = v[1] - (v[6] * d[0] + 2.0 * v[4] * d[1] + v[8] * d[2])
            t[2] = v[2] - (v[7] * d[0] + v[8] * d[1] + 2.0 * v[5] * d[2])
            return t
        t[0] = v[0]
        t[1] = v[1]
        t[2] = v[2]
        if term == 1:
            t[3] = 2.0 * v[0] * d[0]
            t[4] = 2.0 * v[1] * d[1]
            t[5] = 2.0 * v[2] * d[2]
            t[6] = v[0] * d[1] + d[0] * v[1]
            t[7] = v[0] * d[2] + d[0] * v[2]
            t[8] = v[1] * d[2] + d[1] * v[2]
        return t

    @wp.kernel(enable_backward=False)
    def value_walk(sp: wp.array2d(dtype=wp.vec4), values: wp.array2d(dtype=vec9),
                   order: wp.array2d(dtype=int), start: wp.array2d(dtype=int), frame: wp.array2d(dtype=float),
                   extent: wp.array2d(dtype=int), table: int, term: int, out: wp.array2d(dtype=vec9)):
        b, r = wp.tid()
        q4 = sp[b, r]
        q = wp.vec3(q4[0], q4[1], q4[2])
        r2 = frame[b, 4]
        acc = vec9()
        if wp.isfinite(q[0]):
            c = cell_of(q, frame, b)
            for u in range(9):
                runs = row_runs(c, q, u, frame, extent, start, b, table)
                for w in range(3):
                    for t in range(runs[2 * w], runs[2 * w + 1]):
                        p = sp[b, t]
                        d = wp.vec3(p[0] - q[0], p[1] - q[1], p[2] - q[2])
                        if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= r2:
                            acc += value_term(values[b, t], d, term)
        out[b, order[b, r]] = acc

    return value_walk


@functools.cache
def _kernels():
    """All the Warp kernels, wrapped for JAX, made together before any runs (one Warp module,
    compiled once: a kernel added after the first launch would rebuild it)."""
    import warp as wp

    cell_of, key_of, row_runs = _functions()
    count_cells, scatter = _sort_kernels(cell_of, key_of)
    count_lean, scatter_lean = lean_sort_kernels(cell_of, key_of)
    return {
        "count": wp.jax_kernel(count_cells, num_outputs=3, in_out_argnames=["count"]),
        "scatter": wp.jax_kernel(scatter, num_outputs=2),
        "count_lean": wp.jax_kernel(count_lean, num_outputs=3, in_out_argnames=["count"]),
        "scatter_lean": wp.jax_kernel(scatter_lean, num_outputs=2),
        **{f"walk_s{k}_u{u}": wp.jax_kernel(variant_walk_kernel(cell_of, row_runs, k, u), num_outputs=2)
           for k in (1, 3, 9) for u in (1, 4) if (k, u) != (1, 1)},
        "walk": wp.jax_kernel(_walk_kernel(cell_of, row_runs, False), num_outputs=3),
        "walk_second": wp.jax_kernel(_walk_kernel(cell_of, row_runs, True), num_outputs=3),
        "value": wp.jax_kernel(_value_kernel(cell_of, row_runs), num_outputs=1),
    }


def grid_extent(points, use, radius, table: int, variant: Variant = Variant()):
    """(frame (6,) float32, extent (4,) int32) of `SortedCells` for a cloud's valid points (the
    lean variant takes the minimum and maximum in one pass: the same frame, bit for bit, as
    fl(max p - o) = max fl(p - o))."""
    if variant.lean:
        big = jnp.float32(jnp.finfo(jnp.float32).max)
        some = jnp.any(use)
        origin = jnp.where(some, jnp.min(jnp.where(use[:, None], points, big), axis=0), 0.0)
        hi = jnp.where(some, jnp.max(jnp.where(use[:, None], points, -big), axis=0) - origin, 0.0)
        size = cell_side(jnp.max(hi), radius)
    else:
        origin, size = grid_frame(points, use, radius)
        hi = jnp.max(jnp.where(use[:, None], points - origin, 0.0), axis=0)
    radius = jnp.asarray(radius, jnp.float32)
    # +2: the box's cells plus one, a bound whatever the rounding of the kernels' floor.
    cells = jnp.minimum(jnp.floor(hi / size) + 2.0, MAX_EXTENT)
    dense = jnp.prod(cells) <= 0.999 * table  # float32 product of integers: a hair of margin
    dense = dense & (variant.dense != 0)
    frame = jnp.concatenate([origin, jnp.stack([size, radius * radius, 0.5 * (size - radius)])])
    return frame, jnp.concatenate([cells.astype(jnp.int32), dense.astype(jnp.int32)[None]])


@functools.partial(jax.jit, static_argnames=("sort", "variant"))
def build_sorted_cells(points, use, radius, *, sort: str = "counting",
                       variant: Variant = Variant()) -> SortedCells:
    """Sort a cloud by cell on the device (see the module docstring).

    Args:
      points: (N, 3) float32 with unused rows set to anything; use: (N,) bool.
      radius: metres (may be traced).
      sort: one of `SORTS` (static).
      variant: a `Variant` (static): the table's size, the lean passes.
    """
    if sort not in SORTS:
        raise ValueError(f"sort={sort!r}: expected one of {SORTS}")
    n = points.shape[0]
    table = table_size(n, variant)
    frame, extent = grid_extent(points, use, radius, table, variant)
    k = _kernels()
    zeros = jnp.zeros((1, table + 1), jnp.int32)
    dims = {"key": (1, n), "rank": (1, n)}
    if variant.lean and sort == "counting":
        row = points[None]
        count, key, rank = k["count_lean"](row, use[None], frame[None], extent[None], table, zeros,
                                           output_dims=dims)
    else:
        row = jnp.where(use[:, None], points, jnp.inf)[None]  # invalid rows: +inf, key T
        count, key, rank = k["count"](row, frame[None], extent[None], table, zeros, output_dims=dims)
    start = jnp.cumsum(count, axis=1, dtype=jnp.int32) - count  # exclusive: key s's first row
    if sort == "counting":
        dims = {"sorted_points": (1, n), "order": (1, n)}
        sp, order = k["scatter_lean" if variant.lean else "scatter"](row, key, rank, start, output_dims=dims)
        sp, order = sp[0], order[0]
    else:
        order = jnp.argsort(key[0], stable=True).astype(jnp.int32)
        sp = jnp.pad(row[0][order], ((0, 0), (0, 1)))
    return SortedCells(order, sp, start[0], frame, extent)


@functools.partial(jax.jit, static_argnames=("second", "split", "unroll"))
def walk_sorted_cells(cells: SortedCells, *, second: bool = False, split: int = 1, unroll: int = 1):
    """The ball sums of every point of a `build_sorted_cells` cloud, input order: sum (N, 3),
    count (N,)[, outer (N, 6) if `second`]; zeros for invalid rows. `split` > 1 (3 or 9) and
    `unroll` 4 (`Variant`; neither with `second`): each query over that many lanes, their partial
    sums added here; four points loaded at a time."""
    n = cells.order.shape[0]
    args = (cells.sorted_points[None], cells.order[None], cells.start[None], cells.frame[None],
            cells.extent[None], cells.start.shape[0] - 1)
    if (split > 1 or unroll > 1) and not second:
        total, cnt = _kernels()[f"walk_s{split}_u{unroll}"](
            *args, launch_dims=(1, split * n), output_dims={"total": (1, split * n), "cnt": (1, split * n)})
        if split == 1:
            return total[0], cnt[0]
        return total[0].reshape(split, n, 3).sum(0), cnt[0].reshape(split, n).sum(0)
    kernel = _kernels()["walk_second" if second else "walk"]
    dims = {"total": (1, n), "cnt": (1, n), "outer": (1, n if second else 1)}
    total, cnt, outer = kernel(*args, output_dims=dims)
    return (total[0], cnt[0], outer[0]) if second else (total[0], cnt[0])


@float32_kernel
@functools.partial(jax.jit, static_argnames=("second", "sort", "variant"))
def sorted_ball_walk(points, use, radius, *, second: bool = False, sort: str = "counting",
                     variant: Variant = Variant()):
    """`neighbours.ball_walk` with no cell capacity: every row exact.

    Args:
      points: (N, 3) float32 with unused rows set to anything finite; use: (N,) bool.
      radius: metres (may be traced).
      second: also the six second-moment sums (static).
      sort: `SORTS` (static).
      variant: a `Variant` (static; `VARIANTS` by name).

    Returns:
      sum (N, 3), count (N,), truncated (N,) (all False)[, outer (N, 6) if `second`], input order.
    """
    cells = build_sorted_cells(points, use, radius, sort=sort, variant=variant)
    split = lanes(points.shape[0], variant)
    out = walk_sorted_cells(cells, second=second, split=split, unroll=variant.unroll)
    truncated = jnp.zeros(points.shape[:1], bool)
    return (out[0], out[1], truncated, out[2]) if second else (*out, truncated)


@float32_kernel
@functools.partial(jax.jit, static_argnames=("term", "sort", "variant"))
def sorted_value_walk(points, use, radius, values, *, term: str, sort: str = "counting",
                      variant: Variant = Variant()):
    """For every point q: the sum of `term`(v_p, p - q) over the used points p of its closed
    ball (`ball_grad.value_sums`'s semantics, with no cell capacity).

    Args:
      points: (N, 3) float32; use: (N,) bool; radius: metres (may be traced).
      values: (N, F) float32 per-point values, F <= `VALUE_WIDTH`.
      term: a key of `VALUE_TERMS` (static).
      variant: the forward's `Variant` (static): its grid (one lane per query here).

    Returns:
      (N, outputs of the term) float32, input order; zeros for unused rows.
    """
    code, n_out = VALUE_TERMS[term]
    n = points.shape[0]
    cells = build_sorted_cells(points, use, radius, sort=sort, variant=variant)
    v = jnp.asarray(values, jnp.float32)
    v = jnp.pad(v, ((0, 0), (0, VALUE_WIDTH - v.shape[1])))[cells.order]
    (out,) = _kernels()["value"](
        cells.sorted_points[None], v[None], cells.order[None], cells.start[None], cells.frame[None],
        cells.extent[None], cells.start.shape[0] - 1, code, output_dims={"out": (1, n)},
    )
    return out[0][:, :n_out]


__all__ = [
    "MAX_EXTENT", "SORTS", "SortedCells", "VALUE_TERMS", "VALUE_WIDTH", "available", "build_sorted_cells",
    "grid_extent", "sorted_ball_walk", "sorted_value_walk", "table_size", "walk_sorted_cells"
]
