"""Capacities of the fixed-shape kernels: allocated on the host, grown when a run flags overflow.

The jax-md pattern (`jax_md/partition.py`): a capacity is chosen outside jit (`allocate`: from
the data where a cheap pre-pass can, as `cell_capacity_for` does), the kernel runs inside jit
with it and reports an int32 code of `Overflow` bits instead of truncating, and
`run_growing` reruns with the capacities those bits name grown, until nothing is cut. Every
host driver (the scan pipeline, the sweep's ZMS, LoCoMo's contacts) goes through it, and each
returns a `RunInfo` saying what it took.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxzms.common.compile import next_pow2
from jaxzms.kernels import cellgrid
from jaxzms.kernels.overflow import Overflow, names


@dataclasses.dataclass(frozen=True)
class Capacities:
    """Static sizes a kernel run is compiled for (None: that kernel is not part of the run).

    Attributes:
      max_points: rows of an assembled, voxelised cloud.
      cell_capacity: most points scanned per cell of a ball walk's grid (ZMS, normals).
      contact_capacity: most cloud points gathered around a LoCoMo pad.
    """

    max_points: int | None = None
    cell_capacity: int | None = None
    contact_capacity: int | None = None

    def to_json(self) -> dict:
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


GROWS = {
    Overflow.VOXELS_FULL: "max_points",
    Overflow.CELL_CUT: "cell_capacity",
    Overflow.CONTACTS_FULL: "contact_capacity",
}
"""The capacity each growable bit names."""

FATAL = Overflow.INDEX_RANGE | Overflow.VIEW_VOXELS_FULL | Overflow.INVALID_PARAMETER | Overflow.SURFACE_FULL
"""Bits no capacity can fix."""


class CapacityError(RuntimeError):
    """A run overflowed in a way no growth fixes, or still overflowed after every attempt."""


class RunOutcome(NamedTuple):
    """What one run reports to `run_growing`.

    Attributes:
      out: the run's result (any pytree; handed back on success).
      flags: int, the OR of the run's `Overflow` codes.
      need: {capacity name: the size that would have sufficed} where the run knows it (a
        growth takes at least that, rounded up to a power of two, and at least double).
      compile_s, run_s: seconds spent compiling and running.
    """

    out: Any
    flags: int
    need: dict
    compile_s: float = 0.0
    run_s: float = 0.0


@dataclasses.dataclass(frozen=True)
class RunInfo:
    """What a grown run took.

    Attributes:
      capacities: the capacities of the run that succeeded.
      flags: its `Overflow` code (only informational bits, such as BALL_OVER, remain).
      attempts: runs it took (each growth recompiles).
      compile_s, run_s: seconds over all attempts.
    """

    capacities: Capacities
    flags: int = 0
    attempts: int = 1
    compile_s: float = 0.0
    run_s: float = 0.0

    def to_json(self) -> dict:
        return {"capacities": self.capacities.to_json(), "flags": names(self.flags),
                "attempts": self.attempts, "compile_s": self.compile_s, "run_s": self.run_s}


def grown(capacities: Capacities, flags: int, need: dict, limits: dict | None = None) -> Capacities:
    """`capacities` with each one a set bit of `flags` names grown to at least double and at
    least `need[name]` (a power of two), capped at `limits[name]` where given."""
    changes = {}
    for bit, name in GROWS.items():
        old = getattr(capacities, name)
        if not flags & bit or old is None:
            continue
        new = max(2 * old, next_pow2(int(need.get(name, 0))))
        cap = (limits or {}).get(name)
        changes[name] = new if cap is None else min(new, max(cap, old))
    return dataclasses.replace(capacities, **changes)


def run_growing(attempt: Callable[[Capacities], RunOutcome], capacities: Capacities, *,
                max_attempts: int = 6, limits: dict | None = None, what: str = "run"):
    """Run `attempt(capacities)` until its flags hold no growable bit, growing as they say.

    Args:
      attempt: runs the kernel at the given capacities and reports a `RunOutcome`.
      capacities: the first capacities (`allocate`d by the caller).
      max_attempts: runs before giving up.
      limits: optional largest value per capacity name (a capacity that reaches its limit and
        still overflows raises).
      what: the run's name, for error messages.

    Returns:
      (the successful attempt's `out`, RunInfo).

    Raises:
      CapacityError: a FATAL bit was set, a capacity could not grow further, or
        `max_attempts` runs all overflowed.
    """
    compile_s = run_s = 0.0
    growable = functools.reduce(lambda a, b: a | b, GROWS)
    for number in range(1, max_attempts + 1):
        result = attempt(capacities)
        compile_s += result.compile_s
        run_s += result.run_s
        flags = int(result.flags)
        if flags & FATAL:
            raise CapacityError(f"{what}: {', '.join(names(flags & FATAL))} "
                                f"({_explain(flags & FATAL)})")
        if not flags & growable:
            return result.out, RunInfo(capacities, flags, number, compile_s, run_s)
        bigger = grown(capacities, flags, result.need, limits)
        if bigger == capacities:
            raise CapacityError(f"{what}: {', '.join(names(flags & growable))} at the largest "
                                f"capacities {capacities.to_json()}")
        capacities = bigger
    raise CapacityError(f"{what}: {', '.join(names(flags & growable))} still set after "
                        f"{max_attempts} attempts (capacities {capacities.to_json()})")


def _explain(flags: int) -> str:
    text = []
    if flags & Overflow.SURFACE_FULL:
        text.append("the TSDF's fused surface had more zero crossings than its capacity: raise "
                    "--tsdf-max-points (TsdfConfig.max_points)")
    if flags & Overflow.INDEX_RANGE:
        text.append("a point's voxel index floor(p / leaf) does not fit int32: the voxel size is "
                    "too small for the cloud's extent")
    if flags & Overflow.VIEW_VOXELS_FULL:
        text.append("a view's voxel grid overflowed its pixel count")
    if flags & Overflow.INVALID_PARAMETER:
        text.append("a traced voxel size or radius was not finite and > 0: the outputs are NaN")
    return "; ".join(text)


def timed_call(fn, *args):
    """(fn(*args) with its arrays ready, seconds)."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    return out, time.perf_counter() - t0


def usable_rows(points: np.ndarray, valid) -> np.ndarray:
    """(N,) rows the kernels use: finite and in the caller's mask."""
    use = np.all(np.isfinite(points), axis=-1)
    return use if valid is None else use & np.asarray(valid, bool)


@functools.cache
def jitted_fullest_cell(batched: bool = False):
    """Jitted `cellgrid.fullest_cell` of (points, radius, use); `batched`: over leading scenes."""
    def fullest(points, radius, use):
        points = jnp.asarray(points, jnp.float32)
        return cellgrid.fullest_cell(jnp.where(use[:, None], points, 0.0), use, radius)

    return jax.jit(jax.vmap(fullest, in_axes=(0, None, 0)) if batched else fullest)


def fullest_cell(points, radius: float, *, valid=None) -> int:
    """Most points in one slot of the ball walks' cell grid at `radius` (a sort-free pre-pass);
    with leading scene axes, the most over all scenes."""
    pts = np.asarray(points)
    if pts.shape[-2] == 0:
        return 0
    fn = jitted_fullest_cell(pts.ndim == 3)
    return int(np.max(fn(pts, np.float32(radius), usable_rows(pts, valid))))


def cell_capacity_for(points, radii, *, valid=None, at_least: int = 16) -> int:
    """Allocate a `cell_capacity` under which no grid cell is cut at any of `radii`: the fullest
    cell, rounded up to a power of two. With it the ball sums are exact in one run, even where
    a ball holds more points (BALL_OVER is informational)."""
    radii = np.atleast_1d(np.asarray(radii, float))
    fullest = max(fullest_cell(points, float(r), valid=valid) for r in set(radii.tolist()))
    return next_pow2(max(at_least, fullest))


MIN_BUCKET = 256
"""Smallest size class of `bucket_size`."""


def bucket_size(n: int, *, minimum: int = MIN_BUCKET) -> int:
    """The size class of a cloud of n rows: the smallest of minimum, and 2^k and 1.5 x 2^k
    (..., 4096, 6144, 8192, 12288, ...) that holds n. Clouds of one class share one compile of
    every kernel; padding costs at most half the rows (N = 4097..6144 all run at 6144)."""
    n = max(int(n), int(minimum))
    p = next_pow2(n)
    return p * 3 // 4 if p >= 4 and n <= p * 3 // 4 else p


def pad_to_bucket(points, *, valid=None, minimum: int = MIN_BUCKET):
    """A cloud padded to its size class (`bucket_size`), so clouds of nearby sizes share one
    compile (jit compiles once per shape): `(padded, valid)`.

    Args:
      points: (N, 3) array-like, metres.
      valid: optional (N,) bool mask of the rows to use.
      minimum: smallest size class.

    Returns:
      padded: (B, 3) float32, B = bucket_size(N), the points then NaN rows (which every kernel
        treats as invalid, mask or not); valid: (B,) bool, the used rows (finite, in `valid`),
        False on the padding. Results of row-wise kernels come back for row i < N at row i:
        slice them with [:N].
    """
    pts = np.asarray(points, np.float32)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    n = len(pts)
    b = bucket_size(n, minimum=minimum)
    padded = np.full((b, 3), np.nan, np.float32)
    padded[:n] = pts
    use = np.zeros(b, bool)
    use[:n] = usable_rows(pts, valid)
    return padded, use


__all__ = [
    "Capacities", "CapacityError", "FATAL", "GROWS", "MIN_BUCKET", "RunInfo", "RunOutcome",
    "bucket_size", "cell_capacity_for", "fullest_cell", "grown", "jitted_fullest_cell", "pad_to_bucket",
    "run_growing", "timed_call", "usable_rows"
]
