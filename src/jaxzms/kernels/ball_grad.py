"""Derivatives of the ball sums with respect to the points, the neighbour sets held fixed.

`ball_moments` is `neighbours.ball_walk` (any backend) with a custom JVP whose tangent map carries
its own transpose (`_linear_map`), so both `jax.jvp` and `jax.grad`
(and `jax.vjp`, `jacrev` of small clouds) work through ZMS and PCA normals. As PyTorch3D's
`ball_query` does, which points are in which ball is held fixed: the derivative is that of the
sums over the balls as they are at the given points (a point crossing a sphere changes the sums
by a jump, which has no derivative). The radius, the counts and the flags get no derivative.

Both derivative maps are themselves walks of the same cell grid, so memory stays linear in N
(no N x K neighbour matrix). With d_ij = x_j - x_i over j in B_i:

  s1_i = sum_j d_ij,            ds1_i = sum_j dx_j - c_i dx_i,
  s2_i = sum_j d_ij d_ij^T,     ds2_i = sum_j (dx_j d_ij^T + d_ij dx_j^T) - (dx_i s1_i^T + s1_i dx_i^T).

The ball relation is symmetric (closed balls of one radius, and the float32 test
|x_j - x_i|^2 <= rho^2 gives the same answer both ways round), so j in B_i iff i in B_j and the
transpose is a walk over every point's own ball again: with cotangents G1_i (3) and G2_i (the six
second-moment components, as the symmetric M_i of the bilinear form),

  gx_j = sum_{i in B_j} (G1_i - M_i (x_i - x_j)) - c_j G1_j - M_j s1_j.

Exact where no cell around the point was cut (`Overflow.CELL_CUT`): a cut walk scans a
prefix of each cell, which is not a symmetric relation. The walks run on the forward's backend
(`value_sums`: blocked on CPU for small clouds, the fused Pallas kernel on GPU, per query
otherwise).

Order: the first moments' tangent map is ds1 = W dx - c dx, with W the ball-sum operator of the
fixed balls (`ball_sum_p`, a primitive that is linear, its own transpose and batches itself), so
every composition of jvp, vjp and vmap of ZMS works to any order (jax.hessian, jvp of grad,
jacfwd of jacfwd), exact: the points enter W only through the balls. The second moments' map
reads the points as numbers too (d_ij above); it is carried by `lax.custom_linear_solve` and is
first order: their second derivatives (PCA normals) raise (`first_order_only`).
"""

from __future__ import annotations

import functools
import warnings

import jax
import jax.numpy as jnp
import numpy as np
from jax._src import dispatch  # apply_primitive: the eager call of a primitive (as jax.extend's examples)
from jax.core import ShapedArray
from jax.custom_derivatives import SymbolicZero
from jax.extend.core import Primitive
from jax.interpreters import ad, batching, mlir

from jaxzms.kernels import fused_walk, neighbours, warp_sorted_walk
from jaxzms.kernels.cellgrid import SECOND_MOMENT_PAIRS, build_cell_grid, inverse_permutation
from jaxzms.kernels.checks import float32_kernel
from jaxzms.kernels.neighbours import WalkImpl
from jaxzms.kernels.warp_sorted_variants import VARIANTS


def _cols(a):
    """The last axis of an array as a tuple of arrays."""
    return tuple(a[..., i] for i in range(a.shape[-1]))


def _value_chunk(sorted_points, sorted_values, r2, x, first, size, nxt, term, n_out: int):
    """Sums of term(values of p, p - x) over the used p within the ball of each of C queries x,
    by the walk of `neighbours.walk_chunk` (`SCAN_BLOCK` candidates per query per step)."""
    n = sorted_points.shape[0]
    rows = jnp.arange(x.shape[0])
    lanes = jnp.arange(neighbours.SCAN_BLOCK, dtype=jnp.int32)

    def body(state):
        k, off, acc = state
        first_k, size_k = first[rows, k], size[rows, k]
        offset = off[:, None] + lanes  # (C, B)
        idx = jnp.minimum(first_k[:, None] + offset, n - 1)
        d = sorted_points[idx] - x[:, None, :]
        inside = (offset < size_k[:, None]) & (jnp.sum(d * d, axis=-1) <= r2)
        d = jnp.where(inside[..., None], d, 0.0)  # +inf rows (invalid points) never enter a term
        t = jnp.stack(term(_cols(sorted_values[idx]), _cols(d)), -1)
        acc = acc + jnp.sum(jnp.where(inside[..., None], t, 0.0), axis=1)
        off = off + neighbours.SCAN_BLOCK
        done = off >= size_k
        k = jnp.where(done, nxt[rows, jnp.minimum(k + 1, 27)], k)
        return k, jnp.where(done, 0, off), acc

    init = (nxt[:, 0], jnp.zeros(x.shape[:1], jnp.int32), jnp.zeros((x.shape[0], n_out), jnp.float32))
    return jax.lax.while_loop(lambda st: jnp.any(st[0] < 27), body, init)[2]


@float32_kernel
def xla_value_sums(points, use, radius, cell_capacity: int, values, term, n_out: int, *,
                   chunk: int | None = None):
    """`value_sums` by the per-query XLA walk (`neighbours.ball_sums`'s), on any backend."""
    n = points.shape[0]
    grid = build_cell_grid(points, use, radius)
    order = grid.order
    chunk = neighbours.default_chunk(n, cell_capacity) if chunk is None else max(1, min(chunk, n))
    start, count, next_cell, _ = neighbours.walk_plan(grid, grid.cell[order], cell_capacity)
    r2 = jnp.asarray(radius, jnp.float32) ** 2
    pad = (-n) % chunk

    def split(a, fill=0):
        a = jnp.pad(a, [(0, pad)] + [(0, 0)] * (a.ndim - 1), constant_values=fill)
        return a.reshape(-1, chunk, *a.shape[1:])

    sorted_values = jnp.asarray(values, jnp.float32)[order]
    acc = jax.lax.map(
        lambda args: _value_chunk(grid.sorted_points, sorted_values, r2, *args, term, n_out),
        (split(points[order]), split(start), split(count), split(next_cell, 27)),
    )
    return acc.reshape(n + pad, -1)[:n][inverse_permutation(order)]


@float32_kernel
def value_sums(points, use, radius, cell_capacity: int, values, term, n_out: int, impl: WalkImpl = "auto"):
    """For every point x_j: sum over the used points x_i of its closed ball of term(v_i, x_i - x_j).

    The same grid, cells, cuts and float32 membership test as the forward walks, by the walk
    `neighbours.walk_backend` picks for the forward (the blocked walk on CPU up to 65,536
    points, the fused Pallas kernel on GPU where the forward takes it or Warp; else per query;
    `warp_sorted`: its own value kernel, `WARP_SORTED_TERMS`, no cell capacity).

    Args:
      points: (N, 3) float32 with unused rows set to anything finite; use: (N,) bool.
      radius: metres (may be traced).
      cell_capacity: most points scanned per cell (static).
      values: (N, F) float32 per-point values v_i.
      term: static function of (v: F arrays, d: 3 arrays) -> `n_out` arrays, elementwise
        (broadcasting) over the candidate arrays.
      impl: the forward's ball walk (`neighbours.WALK_IMPLS`); the derivative walk follows it.

    Returns:
      (N, n_out) float32 sums, input order (rows where `use` is False hold anything).
    """
    backend = neighbours.walk_backend(points.shape[0], impl)
    if backend in VARIANTS and term in WARP_SORTED_TERMS:  # the forward's own grid and balls
        return warp_sorted_walk.sorted_value_walk(points, use, radius, values, term=WARP_SORTED_TERMS[term],
                                                  variant=VARIANTS[backend])
    if backend == "blocked":
        return fused_walk.blocked_value_walk(points, use, radius, cell_capacity, values, term=term,
                                             n_out=n_out)
    gpu = jax.default_backend() == "gpu"
    if backend == "fused" or (backend == "warp" and gpu and neighbours.pallas_triton_available()):
        return fused_walk.fused_value_walk(points, use, radius, cell_capacity, values, term=term, n_out=n_out,
                                           interpret=not gpu)
    return xla_value_sums(points, use, radius, cell_capacity, values, term, n_out)


def _pairs(u, v):
    """The six components u_a v_b + v_a u_b of u v^T + v u^T (`SECOND_MOMENT_PAIRS` order), of
    3-tuples of arrays."""
    return tuple(u[a] * v[b] + v[a] * u[b] for a, b in SECOND_MOMENT_PAIRS)


def _form(m, d):
    """M d for the symmetric M of the bilinear form sum_k G_k (d d^T)_k, G a 6-tuple in
    `SECOND_MOMENT_PAIRS` order (M_aa = 2 G_aa, M_ab = M_ba = G_ab), d a 3-tuple."""
    xx, yy, zz, xy, xz, yz = m
    dx, dy, dz = d
    return (2 * xx * dx + xy * dy + xz * dz, xy * dx + 2 * yy * dy + yz * dz, xz * dx + yz * dy + 2 * zz * dz)


def pair_products(u, v):
    """(..., 6) components of u v^T + v u^T for (..., 3) arrays, `SECOND_MOMENT_PAIRS` order."""
    return jnp.stack(_pairs(_cols(u), _cols(v)), -1)


def form_times(m6, d):
    """(..., 3) M d for the bilinear form's (..., 6) components (see `_form`)."""
    return jnp.stack(_form(_cols(m6), _cols(d)), -1)


def first_term(v, d):
    """The walk term of ds1 and of its transpose: v."""
    return tuple(v)


def tangent_term(v, d):
    """The walk term of (ds1, ds2): v and v d^T + d v^T."""
    return tuple(v) + _pairs(v, d)


def transpose_term(v, d):
    """The walk term of the transpose of (ds1, ds2): G1 - M d, v = (G1, G2)."""
    f = _form(v[3:], d)
    return tuple(v[i] - f[i] for i in range(3))


WARP_SORTED_TERMS = {first_term: "first", tangent_term: "tangent", transpose_term: "transpose"}
"""The terms `warp_sorted_walk.sorted_value_walk` computes in its own kernel (by name): with
`impl="warp_sorted"` the derivative walks run over the forward's grid and float32 balls, with no
cell capacity (exact); any other term takes the walks of the other backends."""


def _value_walk(points, use, radius, cell_capacity: int, values, term, n_out: int, impl: str):
    """`value_sums`, cloud by cloud under vmap where the forward is (`mapped_over_clouds`)."""
    def walk(p, u, r, v):
        return value_sums(p, u, r, cell_capacity, v, term, n_out, impl)

    return _per_cloud(walk, points.shape[0], impl)(points, use, radius, values)


def _tangent(cell_capacity: int, second: bool, impl: str, res, dx):
    """The tangents (ds1[, ds2]) of the ball sums for point tangents dx (N, 3)."""
    points, use, radius, count, s1 = res
    dx = jnp.where(use[:, None], dx, 0.0)
    walk = _value_walk(points, use, radius, cell_capacity, dx, tangent_term if second else first_term,
                       9 if second else 3, impl)
    ds1 = walk[:, :3] - count[:, None].astype(jnp.float32) * dx
    if not second:
        return (jnp.where(use[:, None], ds1, 0.0),)
    ds2 = walk[:, 3:] - pair_products(dx, s1)
    return jnp.where(use[:, None], ds1, 0.0), jnp.where(use[:, None], ds2, 0.0)


def _transpose(cell_capacity: int, second: bool, impl: str, res, cts):
    """The cotangent of the points (N, 3) for cotangents (G1[, G2]) of the ball sums."""
    points, use, radius, count, s1 = res
    g1 = jnp.where(use[:, None], jnp.asarray(cts[0], jnp.float32), 0.0)
    if second:
        g2 = jnp.where(use[:, None], jnp.asarray(cts[1], jnp.float32), 0.0)
        g = jnp.concatenate([g1, g2], -1)
        walk = _value_walk(points, use, radius, cell_capacity, g, transpose_term, 3, impl)
        gx = walk - count[:, None].astype(jnp.float32) * g1 - form_times(g2, s1)
    else:
        walk = _value_walk(points, use, radius, cell_capacity, g1, first_term, 3, impl)
        gx = walk - count[:, None].astype(jnp.float32) * g1
    return jnp.where(use[:, None], gx, 0.0)


def _ball_sum_impl(points, use, radius, values, *, cell_capacity: int, impl: str):
    """W v over every leading batch axis: for each used x_j, the sum of v_i over the used x_i
    of its closed ball (the forward's grid and cuts, `value_sums` with `first_term`); zeros at
    unused rows."""
    def one(p, u, r, v):
        return value_sums(p, u, r, cell_capacity, v, first_term, v.shape[-1], impl)

    fn = one
    lead = points.ndim - 2
    if lead:  # batched operands: cloud by cloud where vmap would be slow (`mapped_over_clouds`)
        batch = jax.lax.map if mapped_over_clouds(points.shape[-2], impl) else jax.vmap
        for _ in range(lead):
            fn = _over_first_axis(fn, batch)
    return jnp.where(use[..., None], fn(points, use, radius, values), 0.0).astype(values.dtype)


def _over_first_axis(fn, batch):
    """`fn` of four operands mapped over their first axis by `batch` (jax.vmap or jax.lax.map)."""
    if batch is jax.vmap:
        return jax.vmap(fn)
    return lambda *args: jax.lax.map(lambda xs: fn(*xs), args)


ball_sum_p = Primitive("jaxzms_ball_sum")
"""W v, the ball-sum operator of fixed balls applied to per-point values (`_ball_sum_impl`), as a
primitive: linear in `values`, with the balls (the `points` operand) held fixed (its tangent is
dropped); its transpose is itself (the closed balls of one radius are a symmetric relation,
exact where no cell was cut) and it batches by binding itself on stacked operands, so every
composition of jvp, vjp and vmap of ZMS is again W and nothing JAX cannot differentiate. Operands
(..., N, 3) points, (..., N) use, (...) radius, (..., N, F) values; params cell_capacity, impl."""
ball_sum_p.def_impl(functools.partial(dispatch.apply_primitive, ball_sum_p))
ball_sum_p.def_abstract_eval(lambda points, use, radius, values, **_: ShapedArray(values.shape, values.dtype))
mlir.register_lowering(ball_sum_p, mlir.lower_fun(_ball_sum_impl, multiple_results=False))


def _ball_sum_jvp(primals, tangents, **params):
    points, use, radius, values = primals
    out = ball_sum_p.bind(points, use, radius, values, **params)
    dv = tangents[3]
    if type(dv) is ad.Zero:
        return out, ad.Zero(ShapedArray(out.shape, out.dtype))
    return out, ball_sum_p.bind(points, use, radius, dv, **params)


def _ball_sum_transpose(ct, points, use, radius, values, **params):
    if ad.is_undefined_primal(points) or ad.is_undefined_primal(radius):
        raise NotImplementedError("ball_sum_p is linear in its values only (the balls are held fixed)")
    if type(ct) is ad.Zero:
        return None, None, None, ad.Zero(values.aval)
    return None, None, None, ball_sum_p.bind(points, use, radius, ct, **params)


def _ball_sum_batch(args, dims, **params):
    size = next(a.shape[d] for a, d in zip(args, dims) if d is not None)
    args = [batching.bdim_at_front(a, d, size) for a, d in zip(args, dims)]
    return ball_sum_p.bind(*args, **params), 0


ad.primitive_jvps[ball_sum_p] = _ball_sum_jvp
ad.primitive_transposes[ball_sum_p] = _ball_sum_transpose
batching.primitive_batchers[ball_sum_p] = _ball_sum_batch


def ball_sum(points, use, radius, values, cell_capacity: int, impl: WalkImpl = "auto"):
    """(N, F) W v: for each used point x_j, the sum of `values` v_i over the used points x_i of
    its closed ball; the balls held fixed (no derivative in `points`), linear in `values`, its
    own transpose (`ball_sum_p`). Zeros at unused rows."""
    values = jnp.asarray(values)
    return ball_sum_p.bind(jax.lax.stop_gradient(jnp.asarray(points, jnp.float32)), jnp.asarray(use, bool),
                           jnp.asarray(radius, jnp.float32), values, cell_capacity=int(cell_capacity),
                           impl=str(impl))


@functools.partial(jax.custom_jvp, nondiff_argnums=(3, 4, 5))
def ball_moments(points, use, radius, cell_capacity: int, second: bool = False, impl: WalkImpl = "auto"):
    """`neighbours.ball_walk`, differentiable (forward and reverse mode) in `points`.

    Args:
      points: (N, 3) float32 with unused rows set to anything finite; use: (N,) bool.
      radius: metres (may be traced; gets no derivative).
      cell_capacity: most points scanned per cell (static).
      second: also the six second-moment sums (static).
      impl: the ball walk (`neighbours.WALK_IMPLS`, static); the derivative walks follow it.

    Returns:
      sum (N, 3), count (N,), truncated (N,)[, outer (N, 6) if `second`], as `ball_walk`.
    """
    walk = functools.partial(neighbours.ball_walk, cell_capacity=cell_capacity, second=second, impl=impl)
    return _per_cloud(walk, points.shape[0], impl)(points, use, radius)


def mapped_over_clouds(num_points: int, impl: WalkImpl) -> bool:
    """Whether vmap over clouds runs the walk cloud by cloud (`lax.map`) rather than batched: the
    while-loop walks (the blocked walk anywhere, the per-query XLA walk on CPU), batched, run
    every cloud until the slowest cloud's end and were 1.3-3x slower than a Python loop on a
    2-core CPU (experiments/bench_vmap.py); the GPU's fused and Warp walks batch well."""
    backend = neighbours.walk_backend(num_points, impl)
    return backend == "blocked" or (backend == "xla" and jax.default_backend() == "cpu")


def _per_cloud(walk, num_points: int, impl: WalkImpl):
    """`walk(points, use, radius, ...)` as it is, or cloud by cloud under vmap where
    `mapped_over_clouds` (the radius made an array: custom_vmap takes arrays only)."""
    if not mapped_over_clouds(num_points, impl):
        return walk
    mapped = _cloud_by_cloud(walk)
    return lambda points, use, radius, *rest: mapped(points, use, jnp.asarray(radius, jnp.float32), *rest)


def _cloud_by_cloud(fn):
    """`fn` (arrays in, arrays out) whose vmap is `lax.map` over the batch: one cloud at a time,
    each at the unbatched program's speed (unbatched operands broadcast)."""
    wrapped = jax.custom_batching.custom_vmap(fn)

    @wrapped.def_vmap
    def _rule(axis_size, in_batched, *args):
        args = [a if b else jnp.broadcast_to(a, (axis_size, *jnp.shape(a))) for a, b in zip(args, in_batched)]
        out = jax.lax.map(lambda xs: wrapped(*xs), tuple(args))
        return out, jax.tree_util.tree_map(lambda _: True, out)

    return wrapped


def _linear_map(cell_capacity: int, second: bool, impl: str, res, dpoints):
    """The tangent map dx -> (ds1[, ds2]) as a primitive that JAX can transpose and batch.

    `lax.custom_linear_solve` is the public primitive that carries a linear map together with
    its transpose, with batching (vmap) and transposition (grad) rules: its `solve` here is the
    tangent map itself and `transpose_solve` its transpose (`matvec` is never inverted; the
    identity stands in). It wants a square map, so dx is padded to the width of the output.
    """
    k = 9 if second else 3

    def tangent(_, z):
        return jnp.concatenate(_tangent(cell_capacity, second, impl, res, z[:, :3]), -1)

    def transpose(_, ct):
        cts = (ct[:, :3], ct[:, 3:]) if second else (ct,)
        return jnp.pad(_transpose(cell_capacity, second, impl, res, cts), ((0, 0), (0, k - 3)))

    z = jnp.pad(dpoints, ((0, 0), (0, k - 3)))
    out = jax.lax.custom_linear_solve(lambda v: v, z, solve=tangent, transpose_solve=transpose)
    return (out[:, :3], out[:, 3:]) if second else (out,)


@jax.custom_jvp
def first_order_only(x):
    """x; differentiating it raises NotImplementedError. The residuals of the second-moment
    tangent map pass through it: `lax.custom_linear_solve` does not differentiate what its
    solve closes over, so a second derivative (jax.hessian, jvp of grad) of normals would miss
    terms. (ZMS's tangent map reads the points only through which balls hold them, so its
    second derivatives are exact and go unguarded.)"""
    return x


@first_order_only.defjvp
def _first_order_only_jvp(primals, tangents):
    raise NotImplementedError(
        "second derivatives of PCA normals / ball second moments are not supported (jaxzms.kernels."
        "ball_grad is first order there); ZMS's second derivatives are")


RADIUS_HAS_NO_DERIVATIVE = (
    "jaxzms: the ZMS / normals get no derivative with respect to the radius (the balls are held "
    "fixed: the sums are piecewise constant in rho, a point crossing a sphere is a jump); that "
    "derivative is returned as 0")


@functools.partial(ball_moments.defjvp, symbolic_zeros=True)
def _ball_moments_jvp(cell_capacity, second, impl, primals, tangents):
    points, use, radius = primals
    if not isinstance(tangents[2], SymbolicZero):  # someone differentiates the radius
        warnings.warn(RADIUS_HAS_NO_DERIVATIVE, stacklevel=2)
    if isinstance(tangents[0], SymbolicZero):
        tangents = (jnp.zeros(points.shape, jnp.float32), *tangents[1:])
    out = ball_moments(points, use, radius, cell_capacity, second, impl)
    if not second:  # ds1 = W dx - c dx: W a primitive closed under jvp, vjp and vmap
        dx = jnp.where(use[:, None], jnp.asarray(tangents[0], jnp.float32), 0.0)
        walk = ball_sum(points, use, radius, dx, cell_capacity, impl)
        ds1 = jnp.where(use[:, None], walk - out[1][:, None].astype(jnp.float32) * dx, 0.0)
        none = jax.dtypes.float0
        return out, (ds1, np.zeros(out[1].shape, none), np.zeros(out[2].shape, none))
    res = (points, use, radius, out[1], out[0])
    if second:  # the tangent map reads the points and s1 as numbers, not only as balls
        res = (first_order_only(points), use, radius, out[1], first_order_only(out[0]))
    lin = _linear_map(cell_capacity, second, impl, res, jnp.asarray(tangents[0], jnp.float32))
    zero_int = np.zeros(out[1].shape, jax.dtypes.float0)
    zero_bool = np.zeros(out[2].shape, jax.dtypes.float0)
    if second:
        return out, (lin[0], zero_int, zero_bool, lin[1])
    return out, (lin[0], zero_int, zero_bool)


__all__ = [
    "RADIUS_HAS_NO_DERIVATIVE", "WARP_SORTED_TERMS", "ball_moments", "ball_sum", "ball_sum_p",
    "first_order_only", "first_term", "form_times", "mapped_over_clouds", "pair_products",
    "tangent_term", "transpose_term", "value_sums", "xla_value_sums"
]
