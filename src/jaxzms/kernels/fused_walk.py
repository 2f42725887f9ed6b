"""The ball walk of `neighbours.ball_walk`, blocked by cell: one fused Pallas kernel on GPU
(Triton backend) and the same block body under `lax.map` elsewhere.

XLA runs `neighbours.ball_sums` as a while loop whose every step is a few separate kernels (and,
on GPU, a device-to-host copy of the loop predicate), four candidate points per query per step.
Here a block takes `block_q` consecutive queries of the slot-sorted cloud (so they share one or
two grid cells), and for each distinct cell among them and each of its 27 neighbour slots
streams that slot's contiguous run of points in tiles of `block_c`: a (block_q x block_c) tile
of distance tests and masked sums. In the Pallas kernel the tile stays in registers, the loops
run on the device, and the run is read in coalesced loads that every query of the cell shares;
under `lax.map` (CPU) the tiles are small enough to stay in cache.

On GPUs the Pallas kernel is many times faster than the per-query XLA walk (BENCHMARKS.md), so
`neighbours.ball_walk` takes it there. The Pallas Triton backend is deprecated in jax 0.11
(Mosaic GPU is its successor); where it no longer imports, `ball_walk` falls back to XLA.

The semantics are `ball_sums`'s exactly: the same grid (`cellgrid.build_cell_grid`), the same
slots, each cell scanned up to `cell_capacity` points, `truncated` where a cell around the query held
more; only the float summation order differs (results agree to float32 rounding).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax.experimental import pallas as pl

from jaxzms.kernels.cellgrid import SECOND_MOMENT_PAIRS, build_cell_grid, inverse_permutation, slot_of
from jaxzms.kernels.checks import float32_kernel

BLOCK_Q = 64
"""Queries per block of the `lax.map` walk (consecutive rows of the slot-sorted cloud)."""
BLOCK_C = 32
"""Candidate points per tile of a slot's run in the `lax.map` walk."""
GPU_BLOCK_Q = 16
"""Queries per program of the Pallas kernel (the fastest of 16, 32, 64 on an H100: the tile
table in BENCHMARKS.md and experiments/results/bench_walk_*.md)."""
GPU_BLOCK_C = 16
"""Candidate points per tile of the Pallas kernel (see GPU_BLOCK_Q)."""
NUM_WARPS = 4
"""Triton warps per program of the Pallas kernel (see GPU_BLOCK_Q)."""


def _block_walk(q, qc, r2, px, py, pz, start, count, *, cell_capacity: int, block_c: int, second: bool,
                values=(), term=None, n_out: int = 0):
    """Ball sums of one block of queries that share few cells.

    Args:
      q, qc: three (B,) float32 query coordinates (+inf: walk nothing), three (B,) int32 cells.
      r2: () float32 squared radius.
      px, py, pz: (N,) sorted point coordinates; start, count: (T,) slot runs. Anything indexable
        with int arrays and scalars: jax arrays, or Pallas refs inside a kernel.
      values, term, n_out: with a `term`, sums of term(v, d) (`n_out` arrays) instead of d (and
        d d^T): v the candidates' `values` ((N,) each, as px), d = p - q, tuples of (B, C) arrays.

    Returns:
      (sums: tuple of 3 (+6 if second; n_out) (B,) float32, count (B,) int32, truncated (B,) int32).
    """
    (qx, qy, qz), (qcx, qcy, qcz) = q, qc
    block_q = qx.shape[0]
    n = px.shape[0]
    table_size = start.shape[0]
    lanes_q = jnp.arange(block_q, dtype=jnp.int32)
    lanes_c = jnp.arange(block_c, dtype=jnp.int32)
    n_acc = n_out if term is not None else 3 + (6 if second else 0)

    def tile(j, state, member, first, size):
        accs, cnt = state
        offset = j * block_c + lanes_c
        idx = jnp.minimum(first + offset, n - 1)
        use_c = offset < size
        dx = px[idx][None, :] - qx[:, None]
        dy = py[idx][None, :] - qy[:, None]
        dz = pz[idx][None, :] - qz[:, None]
        inside = (dx * dx + dy * dy + dz * dz <= r2) & use_c[None, :] & member[:, None]
        d = (dx, dy, dz)
        terms = list(d)
        if term is not None:
            terms = list(term(tuple(v[idx][None, :] for v in values), d))
        elif second:
            terms += [d[a] * d[b] for a, b in SECOND_MOMENT_PAIRS]
        accs = tuple(acc + jnp.sum(jnp.where(inside, t, 0.0), axis=1) for acc, t in zip(accs, terms))
        cnt = cnt + jnp.sum(inside.astype(jnp.int32), axis=1)
        return accs, cnt

    def one_slot(o, carry, cell, member):
        state, trunc = carry
        # lax.rem / lax.div, not % and //: operands are >= 0, and jnp's floor semantics add
        # bool selects that the Triton lowering rejects (i32 vs i1 operands).
        di = jax.lax.rem(o, jnp.int32(3)) - 1  # int32 constants, not Python ints (int64 under x64)
        dj = jax.lax.rem(jax.lax.div(o, jnp.int32(3)), jnp.int32(3)) - 1
        dk = jax.lax.div(o, jnp.int32(9)) - 1
        slot = slot_of(cell[0] + di, cell[1] + dj, cell[2] + dk, table_size)
        first = start[slot]
        full = count[slot]
        size = jnp.minimum(full, cell_capacity)
        steps = jax.lax.div(size + block_c - 1, jnp.int32(block_c))
        state = jax.lax.fori_loop(jnp.int32(0), steps, lambda j, s: tile(j, s, member, first, size), state)
        return state, jnp.maximum(trunc, (full > cell_capacity).astype(jnp.int32))

    def group(carry):
        remaining, state, trunc_q = carry
        lead = jnp.min(jnp.where(remaining > 0, lanes_q, block_q))
        pick = lanes_q == lead  # the lead's cell, by a masked reduction (no gather)
        cell = tuple(jnp.sum(jnp.where(pick, c, 0)) for c in (qcx, qcy, qcz))
        member = (remaining > 0) & (qcx == cell[0]) & (qcy == cell[1]) & (qcz == cell[2])
        # Loop carries are int32, not bool (an i1 scalar carry is the least-trodden path of the
        # Triton lowering).
        state, trunc = jax.lax.fori_loop(
            jnp.int32(0), jnp.int32(27), lambda o, c: one_slot(o, c, cell, member), (state, jnp.int32(0))
        )
        trunc_q = jnp.where(member & (trunc > 0), 1, trunc_q)
        remaining = jnp.where(member, 0, remaining)
        return remaining, state, trunc_q

    zeros_q = jnp.zeros((block_q,), jnp.float32)
    init = (
        jnp.isfinite(qx).astype(jnp.int32),  # invalid and padding rows (+inf) walk nothing
        (tuple(zeros_q for _ in range(n_acc)), jnp.zeros((block_q,), jnp.int32)),
        jnp.zeros((block_q,), jnp.int32),
    )
    _, (accs, cnt), trunc_q = jax.lax.while_loop(lambda c: jnp.max(c[0]) > 0, group, init)
    return accs, cnt, trunc_q


def _walk_kernel(r2_ref, px_ref, py_ref, pz_ref, qx_ref, qy_ref, qz_ref, cx_ref, cy_ref, cz_ref,
                 start_ref, count_ref, *refs, cell_capacity: int, block_c: int, second: bool,
                 n_values: int = 0, term=None, n_out: int = 0):
    # px/py/pz, start, count, values: whole arrays; queries, their cells, outputs: this block.
    value_refs, out_refs = refs[:n_values], refs[n_values:]
    q = (qx_ref[...], qy_ref[...], qz_ref[...])
    qc = (cx_ref[...], cy_ref[...], cz_ref[...])
    accs, cnt, trunc = _block_walk(q, qc, r2_ref[0], px_ref, py_ref, pz_ref, start_ref, count_ref,
                                   cell_capacity=cell_capacity, block_c=block_c, second=second,
                                   values=value_refs, term=term, n_out=n_out)
    for ref, value in zip(out_refs, (*accs, cnt, trunc)):
        ref[...] = value


def _sorted_inputs(points, use, radius, block_q):
    """Grid, sorted coordinates padded to a multiple of block_q (+inf), their cells, r2."""
    n = points.shape[0]
    grid = build_cell_grid(points, use, radius)
    pad = (-n) % block_q
    sp = jnp.pad(grid.sorted_points, ((0, pad), (0, 0)), constant_values=jnp.inf)
    # Invalid rows (+inf, sorted last) and padding rows are no query's neighbour and walk nothing.
    sc = jnp.pad(grid.cell[grid.order], ((0, pad), (0, 0)), mode="edge")
    r2 = jnp.asarray(radius, jnp.float32) ** 2
    return grid, sp, sc, r2


def _unsort(grid, outs, n, second):
    n_acc = 3 + (6 if second else 0)
    inverse = inverse_permutation(grid.order)
    acc = jnp.stack(outs[:3], axis=-1)[:n][inverse]
    cnt = outs[n_acc][:n][inverse]
    truncated = outs[n_acc + 1][:n][inverse] > 0
    if second:
        return acc, cnt, truncated, jnp.stack(outs[3:n_acc], axis=-1)[:n][inverse]
    return acc, cnt, truncated


def _pallas_walk(grid, sp, sc, r2, values, *, cell_capacity, second, block_q, block_c, num_warps,
                 interpret, term=None, n_out=0):
    """The Pallas call of the walk over sorted, padded inputs: the raw per-row outputs (sums,
    count, truncated), sorted order."""
    from jax.experimental.pallas import triton as plt

    total = sp.shape[0]
    n_acc = n_out if term is not None else 3 + (6 if second else 0)
    out_shape = (
        [jax.ShapeDtypeStruct((total,), jnp.float32)] * n_acc
        + [jax.ShapeDtypeStruct((total,), jnp.int32)] * 2
    )
    kernel = functools.partial(_walk_kernel, cell_capacity=cell_capacity, block_c=block_c, second=second,
                               n_values=len(values), term=term, n_out=n_out)
    whole = pl.BlockSpec()
    block = pl.BlockSpec((block_q,), lambda i: (i,))
    return pl.pallas_call(
        kernel,
        out_shape=out_shape,
        grid=(total // block_q,),
        in_specs=[whole] * 4 + [block] * 6 + [whole] * (2 + len(values)),
        out_specs=[block] * len(out_shape),
        interpret=interpret,
        compiler_params=None if interpret else plt.CompilerParams(num_warps=num_warps),
    )(r2.reshape(1), *(sp[:, i] for i in range(3)), *(sp[:, i] for i in range(3)),
      *(sc[:, i] for i in range(3)), grid.start, grid.count, *values)


@float32_kernel
@functools.partial(
    jax.jit, static_argnames=("cell_capacity", "second", "block_q", "block_c", "num_warps", "interpret")
)
def fused_ball_walk(points, use, radius, cell_capacity: int, *, second: bool = False,
                    block_q: int = GPU_BLOCK_Q, block_c: int = GPU_BLOCK_C,
                    num_warps: int = NUM_WARPS, interpret: bool = False):
    """`neighbours.ball_walk` as one Pallas kernel (GPU): same arguments, same results.

    Args:
      points: (N, 3) float32 with unused rows set to anything finite; use: (N,) bool.
      radius: metres (may be traced).
      cell_capacity: most points scanned per cell (static).
      second: also the six second-moment sums (static).
      block_q, block_c, num_warps: tile shape and Triton warps (static, powers of two).
      interpret: run in Pallas's interpreter (tests on CPU; slow for large clouds, since it
        copies whole arrays per program: use `blocked_ball_walk` there).

    Returns:
      sum (N, 3), count (N,), truncated (N,)[, outer (N, 6) if `second`], input order.
    """
    n = points.shape[0]
    grid, sp, sc, r2 = _sorted_inputs(points, use, radius, block_q)
    outs = _pallas_walk(grid, sp, sc, r2, (), cell_capacity=cell_capacity, second=second, block_q=block_q,
                        block_c=block_c, num_warps=num_warps, interpret=interpret)
    return _unsort(grid, outs, n, second)


def _sorted_values(grid, values, total):
    """(F,) tuple of (total,) float32 columns of `values` (N, F) in slot order, zero-padded."""
    v = jnp.asarray(values, jnp.float32)[grid.order]
    v = jnp.pad(v, ((0, total - v.shape[0]), (0, 0)))
    return tuple(v[:, f] for f in range(v.shape[1]))


def _unsort_values(grid, outs, n, n_out):
    return jnp.stack(outs[:n_out], axis=-1)[:n][inverse_permutation(grid.order)]


@float32_kernel
@functools.partial(jax.jit, static_argnames=("cell_capacity", "term", "n_out", "block_q", "block_c",
                                             "num_warps", "interpret"))
def fused_value_walk(points, use, radius, cell_capacity: int, values, *, term, n_out: int,
                     block_q: int = GPU_BLOCK_Q, block_c: int = GPU_BLOCK_C, num_warps: int = NUM_WARPS,
                     interpret: bool = False):
    """For every point q: the sum of term(v_p, p - q) over the used points p of its closed ball,
    by the fused kernel (`jaxzms.kernels.ball_grad.value_sums`'s semantics; `term` over tuples
    of arrays, see `_block_walk`): (N, n_out) float32, input order."""
    n = points.shape[0]
    grid, sp, sc, r2 = _sorted_inputs(points, use, radius, block_q)
    vals = _sorted_values(grid, values, sp.shape[0])
    outs = _pallas_walk(grid, sp, sc, r2, vals, cell_capacity=cell_capacity, second=False, block_q=block_q,
                        block_c=block_c, num_warps=num_warps, interpret=interpret, term=term, n_out=n_out)
    return _unsort_values(grid, outs, n, n_out)


@float32_kernel
@functools.partial(jax.jit, static_argnames=("cell_capacity", "term", "n_out", "block_q", "block_c"))
def blocked_value_walk(points, use, radius, cell_capacity: int, values, *, term, n_out: int,
                       block_q: int = BLOCK_Q, block_c: int = BLOCK_C):
    """`fused_value_walk` by the block body under `lax.map` (XLA, any backend)."""
    n = points.shape[0]
    grid, sp, sc, r2 = _sorted_inputs(points, use, radius, block_q)
    vals = _sorted_values(grid, values, sp.shape[0])
    outs = _map_blocks(grid, sp, sc, r2, cell_capacity=cell_capacity, block_q=block_q, block_c=block_c,
                       second=False, values=vals, term=term, n_out=n_out)
    return _unsort_values(grid, outs, n, n_out)


def _map_blocks(grid, sp, sc, r2, *, cell_capacity, block_q, block_c, second, values=(), term=None, n_out=0):
    """The block body over every block of the sorted cloud under `lax.map`: flat outputs."""
    px, py, pz = (sp[:, i] for i in range(3))
    cells = tuple(sc[:, i] for i in range(3))

    def one(b):
        rows = b * block_q

        def cut(a):
            return jax.lax.dynamic_slice_in_dim(a, rows, block_q)

        accs, cnt, trunc = _block_walk(
            tuple(cut(a) for a in (px, py, pz)), tuple(cut(c) for c in cells), r2,
            px, py, pz, grid.start, grid.count, cell_capacity=cell_capacity, block_c=block_c, second=second,
            values=values, term=term, n_out=n_out,
        )
        return (*accs, cnt, trunc)

    outs = jax.lax.map(one, jnp.arange(sp.shape[0] // block_q))
    return [o.reshape(-1) for o in outs]


@float32_kernel
@functools.partial(jax.jit, static_argnames=("cell_capacity", "second", "block_q", "block_c"))
def blocked_ball_walk(points, use, radius, cell_capacity: int, *, second: bool = False,
                      block_q: int = BLOCK_Q, block_c: int = BLOCK_C):
    """The fused kernel's block body under `lax.map` (XLA, any backend): same results."""
    n = points.shape[0]
    grid, sp, sc, r2 = _sorted_inputs(points, use, radius, block_q)
    outs = _map_blocks(grid, sp, sc, r2, cell_capacity=cell_capacity, block_q=block_q, block_c=block_c,
                       second=second)
    return _unsort(grid, outs, n, second)


__all__ = [
    "BLOCK_C", "BLOCK_Q", "GPU_BLOCK_C", "GPU_BLOCK_Q", "NUM_WARPS", "blocked_ball_walk",
    "blocked_value_walk", "fused_ball_walk", "fused_value_walk"
]
