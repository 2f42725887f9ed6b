"""The ball walk of `neighbours.ball_walk` as one fused Pallas kernel (GPU, Triton backend).

XLA runs `neighbours.ball_sums` as a while loop whose every step is a few separate kernels (and,
on GPU, a device-to-host copy of the loop predicate), four candidate points per query per step.
Here one program takes `block_q` consecutive queries of the sorted cloud (so they share one or
two grid cells), and for each distinct cell among them and each of its 27 neighbour slots
streams that slot's contiguous run of points in tiles of `block_c`: a (block_q x block_c) tile
of distance tests and masked sums stays in registers, the loops run on the device, and the
cloud is read in coalesced runs that every query of the cell shares.

The semantics are `ball_sums`'s exactly: the same grid (`neighbours.build_cell_grid`), the same
slots, each cell scanned up to `max_nn` points, `truncated` where a cell around the query held
more; only the float summation order differs (results agree to float32 rounding).

On CPU the kernel runs in Pallas's interpreter (for tests); use `neighbours.ball_walk` there.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax.experimental import pallas as pl

from jaxzms.kernels.neighbours import (
    _PAIRS,
    build_cell_grid,
    slot_of,
)

BLOCK_Q = 64
"""Queries per program (consecutive rows of the slot-sorted cloud)."""
BLOCK_C = 32
"""Candidate points per tile of a slot's run."""
NUM_WARPS = 4


def _walk_kernel(r2_ref, px_ref, py_ref, pz_ref, cx_ref, cy_ref, cz_ref, start_ref, count_ref,
                 *out_refs, max_nn: int, block_q: int, block_c: int, second: bool):
    n = px_ref.shape[0]
    table_size = start_ref.shape[0]
    base = pl.program_id(0) * block_q
    rows = base + jnp.arange(block_q, dtype=jnp.int32)
    qx, qy, qz = px_ref[rows], py_ref[rows], pz_ref[rows]
    qcx, qcy, qcz = cx_ref[rows], cy_ref[rows], cz_ref[rows]
    r2 = r2_ref[0]
    lanes_q = jnp.arange(block_q, dtype=jnp.int32)
    lanes_c = jnp.arange(block_c, dtype=jnp.int32)
    n_acc = 3 + (6 if second else 0)
    zeros_q = jnp.zeros((block_q,), jnp.float32)

    def tile(j, state, member, first, size):
        accs, cnt = state
        offset = j * block_c + lanes_c
        idx = jnp.minimum(first + offset, n - 1)
        use_c = offset < size
        dx = px_ref[idx][None, :] - qx[:, None]
        dy = py_ref[idx][None, :] - qy[:, None]
        dz = pz_ref[idx][None, :] - qz[:, None]
        inside = (dx * dx + dy * dy + dz * dz <= r2) & use_c[None, :] & member[:, None]
        d = (dx, dy, dz)
        terms = list(d)
        if second:
            terms += [d[a] * d[b] for a, b in _PAIRS]
        accs = tuple(acc + jnp.sum(jnp.where(inside, t, 0.0), axis=1) for acc, t in zip(accs, terms))
        cnt = cnt + jnp.sum(inside.astype(jnp.int32), axis=1)
        return accs, cnt

    def one_slot(o, carry, cell, member):
        state, trunc = carry
        di = o % 3 - 1
        dj = (o // 3) % 3 - 1
        dk = o // 9 - 1
        slot = slot_of(cell[0] + di, cell[1] + dj, cell[2] + dk, table_size)
        first = start_ref[slot]
        full = count_ref[slot]
        size = jnp.minimum(full, max_nn)
        steps = (size + block_c - 1) // block_c
        state = jax.lax.fori_loop(
            0, steps, lambda j, s: tile(j, s, member, first, size), state
        )
        return state, trunc | (full > max_nn)

    def group(carry):
        remaining, state, trunc_q = carry
        lead = jnp.min(jnp.where(remaining > 0, lanes_q, block_q))
        cell = (cx_ref[base + lead], cy_ref[base + lead], cz_ref[base + lead])
        member = (remaining > 0) & (qcx == cell[0]) & (qcy == cell[1]) & (qcz == cell[2])
        state, trunc = jax.lax.fori_loop(
            0, 27, lambda o, c: one_slot(o, c, cell, member), (state, jnp.bool_(False))
        )
        trunc_q = jnp.where(member & trunc, 1, trunc_q)
        remaining = jnp.where(member, 0, remaining)
        return remaining, state, trunc_q

    init = (
        jnp.ones((block_q,), jnp.int32),
        (tuple(zeros_q for _ in range(n_acc)), jnp.zeros((block_q,), jnp.int32)),
        jnp.zeros((block_q,), jnp.int32),
    )
    _, (accs, cnt), trunc_q = jax.lax.while_loop(
        lambda c: jnp.max(c[0]) > 0, group, init
    )
    for ref, acc in zip(out_refs[:n_acc], accs):
        ref[rows] = acc
    out_refs[n_acc][rows] = cnt
    out_refs[n_acc + 1][rows] = trunc_q


@functools.partial(
    jax.jit, static_argnames=("max_nn", "second", "block_q", "block_c", "num_warps", "interpret")
)
def fused_ball_walk(points, use, radius, max_nn: int, *, second: bool = False,
                    block_q: int = BLOCK_Q, block_c: int = BLOCK_C, num_warps: int = NUM_WARPS,
                    interpret: bool = False):
    """`neighbours.ball_walk` as one Pallas kernel: same arguments, same results.

    Args:
      points: (N, 3) float32 with unused rows set to anything finite; use: (N,) bool.
      radius: metres (may be traced).
      max_nn: most points scanned per cell (static).
      second: also the six second-moment sums (static).
      block_q, block_c, num_warps: tile shape and Triton warps (static, powers of two).
      interpret: run in Pallas's interpreter (CPU tests).

    Returns:
      sum (N, 3), count (N,), truncated (N,)[, outer (N, 6) if `second`], input order.
    """
    from jax.experimental.pallas import triton as plt

    n = points.shape[0]
    grid = build_cell_grid(points, use, radius)
    pad = (-n) % block_q
    order = grid.order
    sp = jnp.pad(grid.sorted_points, ((0, pad), (0, 0)), constant_values=jnp.inf)
    # Padding rows get the cell of the last row: a far corner is not needed, the +inf points
    # are inside no ball, and they are dropped below.
    sc = jnp.pad(grid.cell[order], ((0, pad), (0, 0)), mode="edge")
    total = n + pad
    r2 = (jnp.asarray(radius, jnp.float32) ** 2).reshape(1)
    n_acc = 3 + (6 if second else 0)
    out_shape = (
        [jax.ShapeDtypeStruct((total,), jnp.float32)] * n_acc
        + [jax.ShapeDtypeStruct((total,), jnp.int32)] * 2
    )
    kernel = functools.partial(
        _walk_kernel, max_nn=max_nn, block_q=block_q, block_c=block_c, second=second
    )
    outs = pl.pallas_call(
        kernel,
        out_shape=out_shape,
        grid=(total // block_q,),
        interpret=interpret,
        compiler_params=None if interpret else plt.CompilerParams(num_warps=num_warps),
    )(r2, sp[:, 0], sp[:, 1], sp[:, 2], sc[:, 0], sc[:, 1], sc[:, 2], grid.start, grid.count)
    inverse = jnp.zeros((n,), jnp.int32).at[order].set(jnp.arange(n, dtype=jnp.int32))
    acc = jnp.stack(outs[:3], axis=-1)[:n][inverse]
    cnt = outs[n_acc][:n][inverse]
    truncated = outs[n_acc + 1][:n][inverse] > 0
    if second:
        return acc, cnt, truncated, jnp.stack(outs[3:n_acc], axis=-1)[:n][inverse]
    return acc, cnt, truncated
