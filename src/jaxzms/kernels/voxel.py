"""Pass-through crop and the hashed voxel grid (PCL VoxelGrid semantics)."""

from __future__ import annotations

import os
from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

from jaxzms.kernels import hashing, warp_voxel, warp_walk
from jaxzms.kernels.checks import (
    capacity,
    finite_rows,
    float32_kernel,
    imprecise_rows,
    points_array,
    positive,
    traced_parameter,
    valid_mask,
)
from jaxzms.kernels.overflow import Overflow, flag, is_exact

# floor(x / leaf) must fit in int32; beyond this the voxel index is not representable.
_INDEX_LIMIT = 2.0**31 - 256


class VoxelGrid(NamedTuple):
    """Result of `voxel_down_sample`.

    Attributes:
      points: (M, 3) float32, metres: the centroid of each occupied voxel; zeros past `count`.
      valid: (M,) bool, True for the first `count` rows.
      count: () int32, number of occupied voxels (may exceed M, see `overflow`).
      overflow: () bool, True if occupied voxels did not fit in M rows (the rows past M are
        dropped), a valid point was so far out that its voxel index does not fit in int32, or a
        traced leaf was not finite and > 0 (then `points` are NaN).
      flags: () int32 `Overflow` code saying which: VOXELS_FULL, INDEX_RANGE, INVALID_PARAMETER.
      index: (N,) int32, the inverse map: the output row of each input point's voxel, -1 for
        points not used (invalid, masked, out of index range, or in a voxel past M); with it
        any per-point attribute follows the grid (`jax.ops.segment_sum` by `index`), as
        Open3D's `voxel_down_sample_and_trace`.
      features: (M, F) float32 per-voxel means of the `features` given (PCL's VoxelGrid
        averages every field); zeros past `count`; None where no features were given.
      exact: (property) () bool, no bit set: every occupied voxel is in the output.
    """

    points: jax.Array
    valid: jax.Array
    count: jax.Array
    overflow: jax.Array
    flags: jax.Array
    index: jax.Array | None = None
    features: jax.Array | None = None

    @property
    def exact(self):
        """() bool: `overflow.is_exact(flags)`, no bit that changes the answer is set (no CELL_CUT,
        VOXELS_FULL, INDEX_RANGE, INVALID_PARAMETER): every occupied voxel is in the output. `overflow` is
        wider: any capacity exceeded, BALL_OVER included."""
        return is_exact(self.flags)


@float32_kernel
def crop_box(points: ArrayLike, valid: ArrayLike | None, lower: ArrayLike, upper: ArrayLike) -> jax.Array:
    """The pass-through filter: keep points with lower <= p <= upper on every axis.

    Use +-inf in `lower` / `upper` to leave an axis open (PCL's PassThrough on one field).

    Args:
      points: (..., N, 3) float, metres.
      valid: (..., N) bool or None.
      lower, upper: (3,) bounds, metres.

    Returns:
      (..., N) bool: valid and inside the box (NaN points are never inside).
    """
    points = points_array("points", points)
    lower = jnp.asarray(lower, jnp.float32)
    upper = jnp.asarray(upper, jnp.float32)
    if lower.shape != (3,) or upper.shape != (3,):
        raise ValueError(f"lower and upper must have shape (3,), got {lower.shape}, {upper.shape}")
    inside = jnp.all((points >= lower) & (points <= upper), axis=-1)
    valid = valid_mask("valid", valid, points.shape[:-1])
    return inside if valid is None else inside & valid


def voxel_indices(points: jax.Array, voxel_size) -> tuple[jax.Array, jax.Array]:
    """PCL's voxel index floor(p * (1.0f / leaf)) in float32, and whether it fits int32.

    Args:
      points: (N, 3) float32.
      voxel_size: scalar leaf size, metres.

    Returns:
      (N, 3) int32 indices, (N,) bool fits.
    """
    inverse = jnp.float32(1.0) / jnp.asarray(voxel_size, jnp.float32)
    scaled = jnp.floor(points * inverse)
    fits = jnp.all(jnp.abs(scaled) < _INDEX_LIMIT, axis=-1)
    scaled = jnp.where(fits[:, None], scaled, 0.0)
    return scaled.astype(jnp.int32), fits


VoxelImpl = Literal["auto", "xla", "warp"]
"""The `impl=` of the voxel grid (`VOXEL_IMPLS`)."""

VOXEL_IMPLS = ("auto", "xla", "warp")
"""The voxel grid's groupings, chosen by `voxel_down_sample(impl=)`: `xla` (`xla_voxel_groups`),
`warp` (`jaxzms.kernels.warp_voxel`: GPU, or Warp's CPU backend) or `auto` (xla). The Warp
grouping is the faster on a GPU (about 2x XLA's, ahead of torch.unique: BENCHMARKS.md), but its
sums are not differentiable, so `auto` keeps the XLA grouping, whose centroids are; ask for
`impl="warp"` where speed matters and no gradient flows."""

VOXEL_ENV = "JAXZMS_VOXEL"
"""Environment variable choosing the voxel grouping where `impl="auto"` (one of `VOXEL_IMPLS`),
for benchmarks; an explicit `impl=` wins over it. Read when the kernel is traced."""


def voxel_backend(impl: VoxelImpl = "auto") -> str:
    """`xla` or `warp`: the grouping that `voxel_down_sample(impl=impl)` runs here (an explicit
    `impl` wins; under `auto`, `VOXEL_ENV` if set)."""
    choice = impl.lower()
    if choice == "auto":
        choice = (os.environ.get(VOXEL_ENV) or "auto").lower()
    if choice not in ("auto", "xla", "warp"):
        raise ValueError(f"voxel grouping {choice!r} (impl= or {VOXEL_ENV}): expected one of {VOXEL_IMPLS}")
    if choice == "warp" and not warp_walk.available():
        raise ValueError(f"the warp voxel grid (impl= or {VOXEL_ENV}) needs warp-lang: "
                         "pip install 'jaxzms[warp]'")
    if choice == "auto":
        return "xla"
    return choice


def xla_voxel_groups(points, keys, use, max_voxels: int):
    """Voxels of the used points through the exact XLA hash table (`hashing.insert`).

    Args:
      points: (N, 3) float32; keys: (N, 3) int32 voxel indices; use: (N,) bool.
      max_voxels: output rows M (static).

    Returns:
      first_of (M,) int32 first point of each voxel (0 past the count), sums (M, 3) of offsets
      from it, counts (M,) float32 points per voxel, count () int32 occupied voxels (may exceed M),
      voxel (N,) int32 voxel number of each point (-1 where unused; may be >= M).
    """
    n, m = points.shape[0], max_voxels
    table = hashing.insert(keys, use, hashing.table_size_for(n))
    index = jnp.arange(n, dtype=jnp.int32)
    owner = table.owner[jnp.maximum(table.slot, 0)]  # first point of each point's voxel
    first = use & (owner == index)
    rank = jnp.cumsum(first, dtype=jnp.int32) - 1  # voxel number of each first point
    count = jnp.sum(first, dtype=jnp.int32)
    voxel = jnp.where(use, rank[owner], m)  # m and beyond: dropped by segment_sum
    offset = jnp.where(use[:, None], points - points[owner], 0.0)
    sums = jax.ops.segment_sum(offset, voxel, num_segments=m)
    counts = jax.ops.segment_sum(use.astype(jnp.float32), voxel, num_segments=m)
    first_of = jax.ops.segment_max(jnp.where(first, index, -1), voxel, num_segments=m)
    return jnp.maximum(first_of, 0), sums, counts, count, jnp.where(use, voxel, -1)


@float32_kernel
def voxel_features(features, index, counts, m: int) -> jax.Array:
    """(M, F) float32 per-voxel means of per-point `features` (N, F) over the inverse map
    `index` (N,) (-1: not counted), given the points per voxel `counts` (M,)."""
    features = jnp.asarray(features, jnp.float32)
    seg = jnp.where(index >= 0, index, m)
    sums = jax.ops.segment_sum(jnp.where((index >= 0)[:, None], features, 0.0), seg, num_segments=m)
    return sums / jnp.maximum(counts, 1.0)[:, None]


@float32_kernel
def voxel_down_sample(points: ArrayLike, voxel_size: float | ArrayLike, *, valid: ArrayLike | None = None,
                      max_voxels: int | None = None, features: ArrayLike | None = None,
                      impl: VoxelImpl = "auto") -> VoxelGrid:
    """Voxel grid filter: one point per occupied voxel, the centroid of its points.

    PCL VoxelGrid semantics: the grid is anchored at the origin, the voxel of p is
    floor(p * (1.0f / voxel_size)) computed in float32 as PCL does, and each occupied voxel gives
    the mean of its points. Voxels are grouped through an exact hash table (keys compared in
    full), so no two voxels are ever merged whatever the leaf size and workspace; there is no
    linearised index to overflow. Centroids are accumulated relative to the voxel's first point,
    so they are accurate to float32 rounding of the result. Output rows are in order of each
    voxel's first point in the input: deterministic, independent of the hash (on a GPU the
    centroid sums are atomic adds, so a centroid may differ in its last bit between runs).

    Args:
      points: (N, 3) float, metres. Rows with NaN or inf are ignored.
      voxel_size: leaf size in metres, > 0 (a scalar; may be traced, e.g. vmapped over a sweep:
        a traced leaf that is not finite and > 0 gives NaN points and INVALID_PARAMETER; a
        concrete one raises ValueError).
      valid: optional (N,) bool mask of points to use.
      max_voxels: static output capacity M; default N (always enough).
      features: optional (N, F) float per-point attributes (intensity, colour channels as
        separate columns, normals, labels as one-hot), averaged per voxel into
        `VoxelGrid.features` (a packed PCL rgb float must be unpacked first: its bits are not a
        number to average).
      impl: the grouping (`VOXEL_IMPLS`, static).

    Returns:
      VoxelGrid, with `index` (the inverse map) and `features` (None unless given).

    Derivatives: the centroids (and averaged features) are differentiable in the points (and
    features) with the voxel assignment held fixed.
    """
    points = points_array("points", points, batch_ok=False)
    positive("voxel_size", voxel_size)
    voxel_size, invalid = traced_parameter(voxel_size)
    n = points.shape[0]
    m = n if max_voxels is None else capacity("max_voxels", max_voxels)
    valid = valid_mask("valid", valid, (n,))
    use = finite_rows(points) if valid is None else valid & finite_rows(points)
    bad = jnp.int32(0) if invalid is None else flag(invalid, Overflow.INVALID_PARAMETER)
    if features is not None and (jnp.ndim(features) != 2 or jnp.shape(features)[0] != n):
        raise ValueError(f"features must have shape ({n}, F), got {jnp.shape(features)}")
    if n == 0:
        zeros = jnp.zeros((m, 3), jnp.float32)
        feats = None if features is None else jnp.zeros((m, jnp.shape(features)[1]), jnp.float32)
        return VoxelGrid(zeros, jnp.zeros((m,), bool), jnp.int32(0), bad != 0, bad,
                         jnp.zeros((0,), jnp.int32), feats)

    keys, fits = voxel_indices(jnp.where(use[:, None], points, 0.0), voxel_size)
    far = jnp.any(use & ~fits)
    use = use & fits
    if voxel_backend(impl) == "warp":
        first_of, sums, counts, count, voxel = warp_voxel.voxel_groups(points, keys, use, m)
    else:
        first_of, sums, counts, count, voxel = xla_voxel_groups(points, keys, use, m)
    index = jnp.where((voxel >= 0) & (voxel < m), voxel, -1).astype(jnp.int32)
    out_valid = jnp.arange(m) < count
    centroid = points[first_of] + sums / jnp.maximum(counts, 1.0)[:, None]
    centroid = jnp.where(out_valid[:, None], centroid, 0.0)
    if invalid is not None:  # a traced leaf that is not finite and > 0: no plausible centroids
        centroid = jnp.where(invalid, jnp.nan, centroid)
    flags = flag(count > m, Overflow.VOXELS_FULL) | flag(far, Overflow.INDEX_RANGE) | flag(
        jnp.any(imprecise_rows(points, use, voxel_size)), Overflow.PRECISION)
    if invalid is not None:  # only that: the stand-in leaf's overflow says nothing of the real one
        flags = jnp.where(invalid, bad, flags)
    feats = None if features is None else voxel_features(features, index, counts, m)
    return VoxelGrid(centroid, out_valid, count, flags != 0, flags, index, feats)


__all__ = [
    "VOXEL_ENV", "VoxelGrid", "VoxelImpl", "crop_box", "voxel_backend", "voxel_down_sample", "voxel_features",
    "voxel_indices", "xla_voxel_groups"
]
