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
      unroll: 1, or 4: each row's runs read while the previous row is walked, and four points
        loaded at a time (more loads in flight: the walk waits on memory, not on arithmetic).
    """

    dense: int = 1
    lean: bool = False
    split: int = 1
    unroll: int = 1


VARIANTS = {
    "warp_sorted": Variant(),
    "warp_sorted_hashed": Variant(dense=0),
    "warp_sorted_dense": Variant(dense=8),
    "warp_sorted_split": Variant(split=3),
    "warp_sorted_lean": Variant(lean=True),
    "warp_sorted_ilp": Variant(unroll=4),
    "warp_sorted2": Variant(dense=8, lean=True, split=3, unroll=4),
}
"""The sorted walks by `impl` name (`neighbours.WALK_IMPLS`): the default; always hashed (a
diagnostic: what the hashed layout costs on a cloud that fits the dense one); a dense table 8x
larger for large clouds; split lanes for small clouds; the lean build; the unrolled walk; and
all of them together."""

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
    if variant.unroll not in (1, 4):
        raise ValueError(f"unroll={variant.unroll}: expected 1 or 4")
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


def variant_walk_kernel(cell_of, row_runs, split: int, unroll: int):
    """The first-moment walk of `Variant.split` and `Variant.unroll`. Thread s n + r walks rows
    s, s + split, ... of sorted row r and writes its partial sums to row s n + out (split 1: the
    default's rows). Unroll 4: the next row's runs are read before the current row is walked, and
    a run is walked four points at a time (four independent loads in flight), each point tested
    and added in the same order as the default walk (the same float32 sums)."""
    import warp as wp

    @wp.func
    def diff(p: wp.vec4, q: wp.vec3) -> wp.vec3:
        return wp.vec3(p[0] - q[0], p[1] - q[1], p[2] - q[2])

    rows = 9 // split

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
            nxt = row_runs(c, q, s, frame, extent, start, b, table)
            for u0 in range(wp.static(rows)):
                runs = nxt
                if wp.static(unroll == 1):
                    runs = row_runs(c, q, s + u0 * wp.static(split), frame, extent, start, b, table)
                elif u0 + 1 < wp.static(rows):
                    nxt = row_runs(c, q, s + (u0 + 1) * wp.static(split), frame, extent, start, b, table)
                for w in range(3):
                    t = int(runs[2 * w])
                    e = runs[2 * w + 1]
                    if wp.static(unroll > 1):
                        while t + 3 < e:
                            d0 = diff(sp[b, t], q)
                            d1 = diff(sp[b, t + 1], q)
                            d2 = diff(sp[b, t + 2], q)
                            d3 = diff(sp[b, t + 3], q)
                            if d0[0] * d0[0] + d0[1] * d0[1] + d0[2] * d0[2] <= r2:
                                acc += d0
                                m += 1
                            if d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2] <= r2:
                                acc += d1
                                m += 1
                            if d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2] <= r2:
                                acc += d2
                                m += 1
                            if d3[0] * d3[0] + d3[1] * d3[1] + d3[2] * d3[2] <= r2:
                                acc += d3
                                m += 1
                            t += 4
                    while t < e:
                        d0 = diff(sp[b, t], q)
                        if d0[0] * d0[0] + d0[1] * d0[1] + d0[2] * d0[2] <= r2:
                            acc += d0
                            m += 1
                        t += 1
        out = s * n + order[b, r]
        total[b, out] = acc
        cnt[b, out] = m

    return wp.kernel(walk, name=f"sorted_walk_s{split}_u{unroll}", enable_backward=False)


__all__ = [
    "DENSE_GROW_MIN_POINTS", "SPLIT_MAX_POINTS", "VARIANTS", "Variant", "lanes", "lean_sort_kernels",
    "table_size", "variant_walk_kernel"
]
