"""Fixed-radius ball sums over the hashed cell grid (`jaxzms.kernels.cellgrid`), exact and
without N x N work.

A ball around a point lies inside the 3 x 3 x 3 cells around that point's cell. Points are
scanned in blocks of slots per cell; the scan stops at the fullest cell that any query meets (a
data-dependent trip count, so the work fits the cloud) and at most at `cell_capacity` points per
cell. Three walks give the same sums (`ball_walk` picks one): the per-query XLA walk here, and
the cell-blocked walk of `jaxzms.kernels.fused_walk` (under `lax.map`, or as one Pallas kernel).
"""

from __future__ import annotations

import functools
import os
from typing import Literal

import jax
import jax.numpy as jnp

from jaxzms.kernels import fused_walk, warp_sorted_walk, warp_walk
from jaxzms.kernels.cellgrid import (
    SECOND_MOMENT_PAIRS,
    CellGrid,
    build_cell_grid,
    inverse_permutation,
    neighbour_cells,
)
from jaxzms.kernels.checks import float32_kernel
from jaxzms.kernels.warp_sorted_variants import VARIANTS

SCAN_BLOCK = 4
"""Points of a cell scanned per query in one step of the candidate loop."""


def default_chunk(num_queries: int, cell_capacity: int = 64) -> int:
    """Queries per chunk: on CPU small, so temporaries stay in cache, and smaller still for
    big cells, where walk lengths vary more and a chunk runs as long as its longest walk
    (the measurements behind the two sizes are in BENCHMARKS.md); all at once elsewhere."""
    if jax.default_backend() == "cpu":
        return min(num_queries, 8192 if cell_capacity <= 64 else 2048)
    return num_queries


def walk_plan(grid: CellGrid, query_cell: jax.Array, cell_capacity: int):
    """Where each query's walk goes: the runs of its 27 neighbour slots, cut to `cell_capacity`.

    Returns:
      start, count: (Q, 28) int32 first sorted row and points to scan per slot (a sentinel slot
        27 appended); next_cell: (Q, 28) the first non-empty slot at or after k (27: none);
      truncated: (Q,) bool, some slot held more than `cell_capacity` points.
    """
    start, count = neighbour_cells(grid, query_cell)
    truncated = jnp.any(count > cell_capacity, axis=1)
    count = jnp.minimum(count, cell_capacity)
    ranks = jnp.where(count > 0, jnp.arange(27, dtype=jnp.int32), 27)
    next_cell = jax.lax.cummin(ranks, axis=1, reverse=True)
    pad = ((0, 0), (0, 1))
    return jnp.pad(start, pad), jnp.pad(count, pad), jnp.pad(next_cell, pad, constant_values=27), truncated


def walk_chunk(sorted_points, r2, x, first, size, nxt, *, second: bool):
    """Ball sums of a chunk of C queries x (C, 3) over their planned slots (`walk_plan` rows
    first, size, nxt: (C, 28)), `SCAN_BLOCK` candidates per query per step, until the chunk's
    longest walk ends. Returns (sum (C, 3), count (C,), outer (C, 6 or 0))."""
    n = sorted_points.shape[0]
    rows = jnp.arange(x.shape[0])
    lanes = jnp.arange(SCAN_BLOCK, dtype=jnp.int32)

    def body(state):
        k, off, acc, cnt, acc2 = state
        first_k, size_k = first[rows, k], size[rows, k]
        offset = off[:, None] + lanes  # (C, B)
        d = sorted_points[jnp.minimum(first_k[:, None] + offset, n - 1)] - x[:, None, :]
        inside = (offset < size_k[:, None]) & (jnp.sum(d * d, axis=-1) <= r2)
        acc = acc + jnp.sum(jnp.where(inside[..., None], d, 0.0), axis=1)
        cnt = cnt + jnp.sum(inside, axis=1, dtype=jnp.int32)
        if second:
            dd = jnp.stack([d[..., i] * d[..., j] for i, j in SECOND_MOMENT_PAIRS], axis=-1)
            acc2 = acc2 + jnp.sum(jnp.where(inside[..., None], dd, 0.0), axis=1)
        off = off + SCAN_BLOCK
        done = off >= size_k
        k = jnp.where(done, nxt[rows, jnp.minimum(k + 1, 27)], k)
        return k, jnp.where(done, 0, off), acc, cnt, acc2

    init = (nxt[:, 0], jnp.zeros(x.shape[:1], jnp.int32), jnp.zeros(x.shape, jnp.float32),
            jnp.zeros(x.shape[:1], jnp.int32), jnp.zeros((x.shape[0], 6 if second else 0), jnp.float32))
    _, _, acc, cnt, acc2 = jax.lax.while_loop(lambda st: jnp.any(st[0] < 27), body, init)
    return acc, cnt, acc2


@float32_kernel
def ball_sums(
    grid: CellGrid,
    queries: jax.Array,
    query_cell: jax.Array,
    radius,
    cell_capacity: int,
    *,
    chunk: int | None = None,
    second: bool = False,
) -> tuple[jax.Array, ...]:
    """Sum of (p - q) and number of points p with |p - q| <= radius, for each query q.

    Each query walks its own non-empty cells (`walk_plan`), `SCAN_BLOCK` points per step
    (`walk_chunk`), so its work tracks its own candidate count; a chunk of queries stops when
    its longest walk ends.

    Args:
      grid: from `build_cell_grid`.
      queries: (Q, 3) float32.
      query_cell: (Q, 3) int32 cells of the queries in `grid`.
      radius: metres.
      cell_capacity: most points scanned per cell.
      chunk: queries scanned together (static); default `default_chunk(Q)`.
      second: also sum the second moments (static), for covariances (normals).

    Returns:
      sum: (Q, 3) float32, sum of p - q over the ball.
      count: (Q,) int32.
      truncated: (Q,) bool, some cell around q held more than `cell_capacity` points (not all
        scanned).
      outer: only if `second`: (Q, 6) float32, sums of d_x d_x, d_y d_y, d_z d_z, d_x d_y,
        d_x d_z, d_y d_z with d = p - q.
    """
    q = queries.shape[0]
    chunk = default_chunk(q, cell_capacity) if chunk is None else max(1, min(chunk, q))
    start, count, next_cell, truncated = walk_plan(grid, query_cell, cell_capacity)
    r2 = jnp.asarray(radius, jnp.float32) ** 2
    pad = (-q) % chunk

    def split(a, fill=0):
        a = jnp.pad(a, [(0, pad)] + [(0, 0)] * (a.ndim - 1), constant_values=fill)
        return a.reshape(-1, chunk, *a.shape[1:])

    acc, cnt, acc2 = jax.lax.map(
        lambda args: walk_chunk(grid.sorted_points, r2, *args, second=second),
        (split(queries), split(start), split(count), split(next_cell, 27)),
    )
    acc = acc.reshape(-1, 3)[:q]
    cnt = cnt.reshape(-1)[:q]
    if second:
        return acc, cnt, truncated, acc2.reshape(-1, 6)[:q]
    return acc, cnt, truncated


WalkImpl = Literal["auto", "xla", "blocked", "fused", "warp", "warp_sorted", "warp_sorted_hashed",
                   "warp_sorted_dense", "warp_sorted_split", "warp_sorted_lean", "warp_sorted_ilp",
                   "warp_sorted2"]
"""The `impl=` of the ball walk and of every kernel above it (`WALK_IMPLS`' names)."""

WALK_IMPLS = ("auto", "xla", "blocked", "fused", "warp", *VARIANTS)
"""The ball walks, chosen by the `impl=` argument of `ball_walk` and the kernels above it:
`xla` (`ball_sums`, per query), `blocked` (the cell-blocked walk of `jaxzms.kernels.fused_walk`
under `lax.map`), `fused` (the same as one Pallas kernel; GPU, else interpreted), `warp` (one
Warp kernel, `jaxzms.kernels.warp_walk`; GPU or Warp's CPU backend), `warp_sorted` (Warp
kernels over a counting-sorted grid with no cell capacity, `jaxzms.kernels.warp_sorted_walk`:
exact at any `cell_capacity`; only when asked for; its exact variants `warp_sorted_*`, named in
`warp_sorted_variants.VARIANTS`, for benchmarks) or `auto` (see `walk_backend`)."""

WALK_ENV = "JAXZMS_WALK"
"""Environment variable choosing the ball walk where `impl="auto"` (one of `WALK_IMPLS`), for
benchmarks; an explicit `impl=` wins over it. It is read when a kernel is traced, so set it
before the first call (`impl=` is part of a jitted function's cache key; the variable is not)."""

CPU_BLOCKED_MAX_POINTS = 65536
"""On CPU `auto` takes the blocked walk up to this many points: its working set (sorted cloud
and slot table, ~1 MB) then stays in the core's cache, and it beats the per-query walk; above
it its serial tile loads miss cache and it loses (BENCHMARKS.md, "walk implementations")."""


GPU_WALK = "warp_sorted_split"
"""The walk `auto` takes on a GPU where warp-lang imports: the counting-sorted Warp walk, each
query split over 3 lanes below 131,072 rows, exact at any `cell_capacity`. It was the fastest
measured walk on a GPU but for a sparse cloud with small balls (BENCHMARKS.md, H200 2026-12-23);
the fused Pallas and old Warp walks `auto` took before stay selectable."""


def walk_backend(num_points: int = 0, impl: WalkImpl = "auto") -> str:
    """`xla`, `blocked`, `fused`, `warp` or `warp_sorted`: the ball walk that
    `ball_walk(impl=impl)` runs here for a cloud of `num_points` rows (an explicit `impl` wins;
    under `auto`, `WALK_ENV` if set). `auto` means on GPU `GPU_WALK` where warp-lang imports,
    else fused where Pallas's Triton backend imports, else xla; on CPU blocked up to
    `CPU_BLOCKED_MAX_POINTS` points, xla above. Defaults follow measurements (BENCHMARKS.md)."""
    choice = impl.lower()
    if choice == "auto":
        choice = (os.environ.get(WALK_ENV) or "auto").lower()
    if choice not in WALK_IMPLS:
        raise ValueError(f"ball walk {choice!r} (impl= or {WALK_ENV}): expected one of {WALK_IMPLS}")
    if (choice == "warp" or choice in VARIANTS) and not warp_walk.available():
        raise ValueError(f"the warp ball walk (impl= or {WALK_ENV}) needs warp-lang: "
                         "pip install 'jaxzms[warp]'")
    if choice != "auto":
        return choice
    if jax.default_backend() == "gpu":
        if warp_walk.available():
            return GPU_WALK
        return "fused" if pallas_triton_available() else "xla"
    if jax.default_backend() != "cpu":
        return "xla"
    return "blocked" if num_points <= CPU_BLOCKED_MAX_POINTS else "xla"


@functools.cache
def pallas_triton_available() -> bool:
    """Whether Pallas's Triton backend (the fused walk's) imports here."""
    try:  # deprecated in jax 0.11 (Mosaic GPU is its successor): fall back once it is gone
        from jax.experimental.pallas import triton
    except ImportError:
        return False
    return hasattr(triton, "CompilerParams")  # what fused_walk uses of it


@float32_kernel
def ball_walk(points: jax.Array, use: jax.Array, radius, cell_capacity: int, *, second: bool = False,
              impl: WalkImpl = "auto"):
    """`ball_sums` of every point over its own closed ball, back in input order.

    On GPU this runs as one Warp kernel (`jaxzms.kernels.warp_walk`, where warp-lang is
    installed) or one fused Pallas kernel of the cell-blocked walk (`jaxzms.kernels.fused_walk`);
    on CPU as the blocked walk under `lax.map` for small clouds and as `ball_sums` (per query)
    for large ones. Same results; `impl` picks one (`WALK_IMPLS`; `walk_backend` says which
    `auto` takes).

    Args:
      points: (N, 3) float32 with unused rows set to anything finite; use: (N,) bool.

    Returns:
      sum (N, 3), count (N,), truncated (N,)[, outer (N, 6) if `second`], as `ball_sums`;
      rows where `use` is False hold anything.
    """
    backend = walk_backend(points.shape[0], impl)
    if backend == "blocked":
        return fused_walk.blocked_ball_walk(points, use, radius, cell_capacity, second=second)
    if backend == "warp":
        return warp_walk.warp_ball_walk(points, use, radius, cell_capacity, second=second)
    if backend in VARIANTS:  # no cell capacity: truncated is all False
        variant = VARIANTS[backend]
        return warp_sorted_walk.sorted_ball_walk(points, use, radius, second=second, variant=variant)
    if backend == "fused":
        return fused_walk.fused_ball_walk(
            points, use, radius, cell_capacity, second=second, interpret=jax.default_backend() != "gpu"
        )
    return xla_ball_walk(points, use, radius, cell_capacity, second=second)


@float32_kernel
def xla_ball_walk(points: jax.Array, use: jax.Array, radius, cell_capacity: int, *, second: bool = False):
    """`ball_walk` through XLA ops (`ball_sums` over the sorted cloud), on any backend."""
    grid = build_cell_grid(points, use, radius)
    # Query in slot order: consecutive queries share cells, so gathers hit cache.
    order = grid.order
    out = ball_sums(grid, points[order], grid.cell[order], radius, cell_capacity, second=second)
    inverse = inverse_permutation(order)
    return tuple(o[inverse] for o in out)


__all__ = [
    "CPU_BLOCKED_MAX_POINTS", "SCAN_BLOCK", "WALK_ENV", "ball_sums", "ball_walk", "default_chunk",
    "GPU_WALK", "WalkImpl", "pallas_triton_available", "walk_backend", "walk_chunk", "walk_plan",
    "xla_ball_walk"
]
