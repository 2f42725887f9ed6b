"""The variants of the counting-sorted Warp walk (`jaxzms.kernels.warp_sorted_walk`), each exact
and selectable by name (`VARIANTS`, as `impl=` of `zero_moment_shift`), so that one benchmark
run can put them beside the default and Warp's HashGrid (experiments/results/walk_notes.md says
what each should move and why): the key table's size, the build's passes, lanes per query.
Only `warp_sorted_walk` calls the kernel factories here (its `_kernels` makes them with its own
cell and run functions)."""

# ruff: noqa: UP018 (Warp kernels: float(0.0) and int(0) declare mutable loop variables)
# No `from __future__ import annotations`: Warp evaluates the kernels' annotations itself.

from typing import NamedTuple

from jaxzms.kernels.hashing import table_size_for


class Variant(NamedTuple):
    """How `build_sorted_cells` and the walk run (static; `VARIANTS` names them; the default is
    `warp_sorted`'s). Every variant is exact: the same balls, counts and sums to float32 rounding.

    Attributes:
      dense: the key table of a cloud of N >= `DENSE_GROW_MIN_POINTS` rows holds `dense` times
        `table_size(N)` keys (a power of two), so that a sparse box (a sphere's, 3.4 M cells at 1 M
        points and rho 4 mm) still takes the dense layout; 0: never dense (always hashed slots).
      lean: one min/max pass for the frame, and the mask read by the count and scatter kernels
        (no (N, 3) array of +inf rows written between them).
      split: lanes per query where N < `SPLIT_MAX_POINTS` (1, 3 or 9): lane s walks rows s,
        s + split, ... of the 3 x 3 and the partial sums are added in XLA (more threads for a small
        cloud, whose N threads leave most of a GPU idle).
    """

    dense: int = 1
    lean: bool = False
    split: int = 1


VARIANTS = {
    "warp_sorted": Variant(),
    "warp_sorted_hashed": Variant(dense=0),
    "warp_sorted_dense": Variant(dense=8),
    "warp_sorted_split": Variant(split=3),
    "warp_sorted_lean": Variant(dense=8, lean=True, split=3),
}
"""The sorted walks by `impl` name (`neighbours.WALK_IMPLS`): the default; always hashed (a
diagnostic: what the hashed layout costs on a cloud that fits the dense one); a dense table 8x
larger for large clouds; split lanes for small clouds; all three of the lean build, dense and split."""

DENSE_GROW_MIN_POINTS = 1 << 18
"""Rows from which `Variant.dense` grows the key table (a small cloud's box is small, and a
vmapped batch would pay for every cloud's table)."""

SPLIT_MAX_POINTS = 1 << 17
"""Rows below which `Variant.split` splits each query over lanes."""


def table_size(n: int, variant: Variant = Variant()) -> int:
    """Keys of the grid of an n-point cloud (static): dense cells at most, or hashed slots."""
    grow = max(variant.dense, 1) if n >= DENSE_GROW_MIN_POINTS else 1
    return max(64, table_size_for(n)) * grow


def lanes(n: int, variant: Variant = Variant()) -> int:
    """Lanes per query of the walk of an n-row cloud (static)."""
    if variant.split not in (1, 3, 9):
        raise ValueError(f"split={variant.split}: expected 1, 3 or 9")
    return variant.split if n < SPLIT_MAX_POINTS else 1


def lean_sort_kernels(cell_of, key_of):
    """`warp_sorted_walk`'s sort kernels reading the points and the mask as they are (`Variant.lean`)."""
    import warp as wp

    @wp.kernel(enable_backward=False)
    def count_lean(points: wp.array2d(dtype=wp.vec3), use: wp.array2d(dtype=wp.bool),
                   frame: wp.array2d(dtype=float), extent: wp.array2d(dtype=int), table: int,
                   count: wp.array2d(dtype=int), key: wp.array2d(dtype=int), rank: wp.array2d(dtype=int)):
        b, i = wp.tid()
        p = points[b, i]
        s = table  # the invalid points' key
        if use[b, i] and wp.isfinite(p[0]) and wp.isfinite(p[1]) and wp.isfinite(p[2]):
            c = cell_of(p, frame, b)
            s = key_of(c[0], c[1], c[2], extent, b, table)
        key[b, i] = s
        rank[b, i] = wp.atomic_add(count, b, s, 1)

    @wp.kernel(enable_backward=False)
    def scatter_lean(points: wp.array2d(dtype=wp.vec3), key: wp.array2d(dtype=int),
                     rank: wp.array2d(dtype=int), start: wp.array2d(dtype=int),
                     sorted_points: wp.array2d(dtype=wp.vec4), order: wp.array2d(dtype=int)):
        b, i = wp.tid()
        s = key[b, i]
        r = start[b, s] + rank[b, i]
        p = points[b, i]
        if s == start.shape[1] - 1:  # invalid: +inf, never within a ball
            p = wp.vec3(wp.inf, wp.inf, wp.inf)
        sorted_points[b, r] = wp.vec4(p[0], p[1], p[2], 0.0)
        order[b, r] = i

    return count_lean, scatter_lean


def split_walk_kernel(cell_of, row_runs, split: int):
    """The first-moment walk with each query over `split` lanes (`Variant.split`): thread
    s n + r walks rows s, s + split, ... of sorted row r and writes partial sums to row s n + out."""
    import warp as wp

    def walk(sp: wp.array2d(dtype=wp.vec4), order: wp.array2d(dtype=int), start: wp.array2d(dtype=int),
             frame: wp.array2d(dtype=float), extent: wp.array2d(dtype=int), table: int,
             total: wp.array2d(dtype=wp.vec3), cnt: wp.array2d(dtype=int)):
        b, t0 = wp.tid()
        n = sp.shape[1]
        s = t0 / n
        r = t0 - s * n
        q4 = sp[b, r]
        q = wp.vec3(q4[0], q4[1], q4[2])
        r2 = frame[b, 4]
        acc = wp.vec3(0.0, 0.0, 0.0)
        m = int(0)
        if wp.isfinite(q[0]):
            c = cell_of(q, frame, b)
            for u0 in range(wp.static(9 // split)):
                runs = row_runs(c, q, s + u0 * wp.static(split), frame, extent, start, b, table)
                for w in range(3):
                    for t in range(runs[2 * w], runs[2 * w + 1]):
                        p = sp[b, t]
                        dx = p[0] - q[0]
                        dy = p[1] - q[1]
                        dz = p[2] - q[2]
                        if dx * dx + dy * dy + dz * dz <= r2:
                            acc += wp.vec3(dx, dy, dz)
                            m += 1
        out = s * n + order[b, r]
        total[b, out] = acc
        cnt[b, out] = m

    return wp.kernel(walk, name=f"sorted_walk_split{split}", enable_backward=False)


__all__ = [
    "DENSE_GROW_MIN_POINTS", "SPLIT_MAX_POINTS", "VARIANTS", "Variant", "lanes", "lean_sort_kernels",
    "split_walk_kernel", "table_size"
]
