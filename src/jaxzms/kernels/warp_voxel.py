# ruff: noqa: UP018 (Warp kernels: int(0) declares a mutable loop variable)
"""The hashed voxel grid of `voxel.voxel_down_sample` as three Warp kernels, called from JAX.

1. `claim`: each point finds its voxel's slot in an open-addressing table by compare-and-swap
   (the slot's first claimant fixes the voxel; a point whose voxel differs walks on), so no
   two voxels ever share a slot; 2. `first`: the slot's lowest point index, by atomic min;
   3. `accumulate`: each point adds its offset from that first point to its voxel's row. Between
   2 and 3 XLA numbers the voxels by a cumulative sum over the first points, so rows come in
   order of each voxel's first point in the input, as the XLA grid's do.

The voxel index is computed in the JAX wrapper, floor(p * (1.0f / leaf)) in float32 (PCL's
arithmetic, `voxel.voxel_indices`), and handed to the kernels, so both paths group the same
points. Centroids are the first point plus the mean offset; the sums are atomic float adds, so a
centroid may differ from the XLA grid's (and between runs) in its last bits.

Runs under `jax.jit` and `jax.vmap` on GPU and on Warp's CPU backend (the tests use that
against NumPy). warp-lang is the optional `warp` extra.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from jaxzms.kernels import warp_walk
from jaxzms.kernels.hashing import EMPTY


@functools.cache
def _kernels():
    """The Warp kernels, wrapped for JAX (compiled once per device on first use)."""
    import warp as wp

    mix3 = warp_walk.hash_function()  # initialises Warp
    empty = wp.constant(int(EMPTY))

    @wp.func
    def home(i: int, j: int, k: int, mask: int) -> int:
        return int(mix3(i, j, k) & wp.uint32(mask))

    @wp.kernel(enable_backward=False)
    def claim(use: wp.array2d(dtype=int), key: wp.array2d(dtype=wp.vec3i), owner: wp.array2d(dtype=int),
              slot: wp.array2d(dtype=int)):
        b, i = wp.tid()
        s = int(-1)
        if use[b, i] != 0:
            mask = owner.shape[1] - 1
            k = key[b, i]
            s = home(k[0], k[1], k[2], mask)
            searching = int(1)
            while searching != 0:
                o = wp.atomic_cas(owner, b, s, empty, i)
                if o == empty or key[b, o] == k:
                    searching = 0
                else:
                    s = (s + 1) & mask
        slot[b, i] = s

    @wp.kernel(enable_backward=False)
    def first(slot: wp.array2d(dtype=int), lowest: wp.array2d(dtype=int)):
        b, i = wp.tid()
        s = slot[b, i]
        if s >= 0:
            wp.atomic_min(lowest, b, s, i)

    @wp.kernel(enable_backward=False)
    def accumulate(points: wp.array2d(dtype=wp.vec3), anchor: wp.array2d(dtype=int),
                   voxel: wp.array2d(dtype=int), sums: wp.array2d(dtype=wp.vec4)):
        b, i = wp.tid()
        v = voxel[b, i]
        if v >= 0 and v < sums.shape[1]:
            d = points[b, i] - points[b, anchor[b, i]]
            wp.atomic_add(sums, b, v, wp.vec4(d[0], d[1], d[2], 1.0))

    def wrap(kernel, *aliased, outputs=0):
        return wp.jax_kernel(kernel, num_outputs=len(aliased) + outputs, vmap_method="broadcast_all",
                             in_out_argnames=list(aliased))

    return wrap(claim, "owner", outputs=1), wrap(first, "lowest"), wrap(accumulate, "sums")


@functools.partial(jax.jit, static_argnames="max_voxels")
def voxel_groups(points, keys, use, max_voxels: int):
    """`voxel.xla_voxel_groups` by the Warp kernels: the same arguments, the same voxels in
    the same order (first_of, counts, count equal; sums to float32 rounding)."""
    from jaxzms.kernels.hashing import table_size_for

    n, m = points.shape[0], max_voxels
    claim, first, accumulate = _kernels()
    owner = jnp.full((1, table_size_for(n)), EMPTY, jnp.int32)
    _, slot = claim(use.astype(jnp.int32)[None], keys[None], owner, output_dims={"slot": (1, n)})
    (lowest,) = first(slot, jnp.full(owner.shape, EMPTY, jnp.int32))
    slot = slot[0]
    index = jnp.arange(n, dtype=jnp.int32)
    anchor = jnp.where(use, lowest[0][jnp.maximum(slot, 0)], 0)
    is_first = use & (anchor == index)
    rank = jnp.cumsum(is_first, dtype=jnp.int32) - 1
    voxel = jnp.where(use, rank[anchor], -1)
    (sums,) = accumulate(points[None], anchor[None], voxel[None], jnp.zeros((1, m, 4), jnp.float32))
    first_of = jnp.zeros((m,), jnp.int32).at[jnp.where(is_first, rank, m)].set(index, mode="drop")
    return first_of, sums[0, :, :3], sums[0, :, 3], jnp.sum(is_first, dtype=jnp.int32), voxel


__all__ = [
    "voxel_groups"
]
