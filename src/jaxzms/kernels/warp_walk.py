"""The ball walk of `neighbours.ball_walk` as one Warp kernel, called from JAX (`wp.jax_kernel`).

One thread per row of the slot-sorted cloud (`cellgrid.build_cell_grid`): consecutive threads
are neighbours in space, so a warp walks the same cells and its loads of the sorted points are
shared. Each thread visits its 27 neighbour slots, skips those whose cell box lies farther than
the radius from it (most corners and edges of the 3 x 3 x 3 block), streams the rest as
contiguous runs of the sorted coordinates, and writes its sums straight to its input row (no
unsort pass). Against Warp's own `HashGrid` query this saves the point-index indirection, the
cells beyond the ball and two passes over the output.

The semantics are `ball_sums`'s exactly: the same grid, the same slots, each cell scanned up to
`cell_capacity` points, `truncated` where any of the 27 cells held more (pruned or not), the
same float32 test |p - q|^2 <= r^2; only the float summation order differs (and, on a GPU,
NVRTC's contraction of that test into fused multiply-adds, where XLA may contract otherwise:
a point within an ulp of the sphere may then be counted by one and not the other, as with any
two float32 implementations; counts elsewhere are equal).

It runs under `jax.jit` and `jax.vmap` (Warp folds the mapped axis into the launch's first
dimension) on GPU and, through Warp's CPU backend, on CPU (where the XLA walks are the default;
the tests use that path against brute force). warp-lang is the optional `warp` extra.
"""

# ruff: noqa: UP018 (Warp kernels: float(0.0) and int(0) declare mutable loop variables)
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from jaxzms.kernels.cellgrid import build_cell_grid
from jaxzms.kernels.checks import float32_kernel
from jaxzms.kernels.hashing import MIX, PRIMES


def available() -> bool:
    """Whether warp-lang with its JAX interop imports here."""
    import importlib.util

    if importlib.util.find_spec("warp") is None:
        return False
    try:
        import warp as wp

        return hasattr(wp, "jax_kernel")
    except ImportError:
        return False


@functools.cache
def hash_function():
    """`hashing.hash_components` of three int32 components as a Warp function (uint32, before
    the table mask), for the Warp kernels of this module and of `warp_voxel`."""
    import warp as wp

    wp.config.quiet = True
    wp.init()
    p0, p1, p2, mix = (wp.constant(wp.uint32(v)) for v in (*PRIMES, MIX))

    @wp.func
    def mix3(i: int, j: int, k: int) -> wp.uint32:
        h = (wp.uint32(i) * p0) ^ (wp.uint32(j) * p1) ^ (wp.uint32(k) * p2)
        h = h ^ (h >> wp.uint32(16))
        h = h * mix
        return h ^ (h >> wp.uint32(13))

    return mix3


@functools.cache
def grid_functions():
    """The Warp functions of the cell-grid walks (this one and `warp_sorted_walk`): a cell's slot
    and a cell's distance along one axis."""
    import warp as wp

    mix3 = hash_function()

    @wp.func
    def slot(i: int, j: int, k: int, table_size: int) -> int:
        # cellgrid.slot_of: the low six bits from the cell within its 4^3 block, the rest hashed.
        low = (i & 3) | ((j & 3) << 2) | ((k & 3) << 4)
        h = mix3(i >> 2, j >> 2, k >> 2)
        return low | (int(h & wp.uint32(table_size / 64 - 1)) << 6)

    @wp.func
    def gap(q: float, low: float, size: float, d: int, slack: float) -> float:
        # Distance from q to the neighbour cell along one axis (0 within its own column),
        # less a slack that covers the rounding of the grid's floor((p - origin) / size).
        g = float(0.0)
        if d < 0:
            g = q - low
        elif d > 0:
            g = low + size - q
        return wp.max(g - slack, 0.0)

    return slot, gap


@functools.cache
def _kernel():
    """The Warp kernel, wrapped for JAX (compiled once per device on first use)."""
    import warp as wp

    slot, gap = grid_functions()

    @wp.kernel(enable_backward=False)
    def walk(px: wp.array2d(dtype=float), py: wp.array2d(dtype=float), pz: wp.array2d(dtype=float),
             cx: wp.array2d(dtype=int), cy: wp.array2d(dtype=int), cz: wp.array2d(dtype=int),
             order: wp.array2d(dtype=int), start: wp.array2d(dtype=int), count: wp.array2d(dtype=int),
             frame: wp.array2d(dtype=float), cell_capacity: int, table_size: int, second: int,
             sx: wp.array2d(dtype=float), sy: wp.array2d(dtype=float), sz: wp.array2d(dtype=float),
             cnt: wp.array2d(dtype=int), trunc: wp.array2d(dtype=int), outer: wp.array3d(dtype=float)):
        b, r = wp.tid()
        out = order[b, r]
        qx, qy, qz = px[b, r], py[b, r], pz[b, r]
        # frame[b]: origin (3), cell size, squared radius, slack.
        size, r2, slack = frame[b, 3], frame[b, 4], frame[b, 5]
        ax, ay, az = float(0.0), float(0.0), float(0.0)
        m = wp.vector(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, length=6, dtype=float)
        n = int(0)
        cut = int(0)
        if wp.isfinite(qx):
            ci, cj, ck = cx[b, r], cy[b, r], cz[b, r]
            lx = frame[b, 0] + float(ci) * size
            ly = frame[b, 1] + float(cj) * size
            lz = frame[b, 2] + float(ck) * size
            for dk in range(-1, 2):
                gz = gap(qz, lz, size, dk, slack)
                for dj in range(-1, 2):
                    gy = gap(qy, ly, size, dj, slack)
                    for di in range(-1, 2):
                        gx = gap(qx, lx, size, di, slack)
                        s = slot(ci + di, cj + dj, ck + dk, table_size)
                        full = count[b, s]
                        if full > cell_capacity:
                            cut = 1
                        if gx * gx + gy * gy + gz * gz <= r2:
                            first = start[b, s]
                            for t in range(first, first + wp.min(full, cell_capacity)):
                                dx = px[b, t] - qx
                                dy = py[b, t] - qy
                                dz = pz[b, t] - qz
                                if dx * dx + dy * dy + dz * dz <= r2:
                                    ax += dx
                                    ay += dy
                                    az += dz
                                    n += 1
                                    if second != 0:
                                        m += wp.vector(dx * dx, dy * dy, dz * dz, dx * dy, dx * dz, dy * dz,
                                                       length=6, dtype=float)
        sx[b, out] = ax
        sy[b, out] = ay
        sz[b, out] = az
        cnt[b, out] = n
        trunc[b, out] = cut
        if second != 0:
            for c in range(6):
                outer[b, out, c] = m[c]

    return wp.jax_kernel(walk, num_outputs=6, vmap_method="broadcast_all")


@float32_kernel
@functools.partial(jax.jit, static_argnames=("cell_capacity", "second"))
def warp_ball_walk(points, use, radius, cell_capacity: int, *, second: bool = False):
    """`neighbours.ball_walk` as one Warp kernel: same arguments, same results.

    Args:
      points: (N, 3) float32 with unused rows set to anything finite; use: (N,) bool.
      radius: metres (may be traced).
      cell_capacity: most points scanned per cell (static).
      second: also the six second-moment sums (static).

    Returns:
      sum (N, 3), count (N,), truncated (N,)[, outer (N, 6) if `second`], input order.
    """
    n = points.shape[0]
    grid = build_cell_grid(points, use, radius)
    radius = jnp.asarray(radius, jnp.float32)
    # Half the cells' margin over the radius: several times the floor's rounding (cellgrid).
    slack = 0.5 * (grid.cell_size - radius)
    frame = jnp.concatenate([grid.origin, jnp.stack([grid.cell_size, radius * radius, slack])])
    sp, sc = grid.sorted_points, grid.cell[grid.order]
    table_size = grid.start.shape[0]
    row = (1, n)
    dims = {**dict.fromkeys(("sx", "sy", "sz", "cnt", "trunc"), row), "outer": (1, n if second else 1, 6)}
    outs = _kernel()(
        *(sp[:, i].reshape(row) for i in range(3)), *(sc[:, i].reshape(row) for i in range(3)),
        grid.order.reshape(row), grid.start[None], grid.count[None], frame[None],
        cell_capacity, table_size, int(second),
        output_dims=dims,
    )
    sx, sy, sz, cnt, trunc, outer = (o[0] for o in outs)
    result = (jnp.stack([sx, sy, sz], axis=-1), cnt, trunc > 0)
    return (*result, outer) if second else result


__all__ = [
    "available", "grid_functions", "hash_function", "warp_ball_walk"
]
