"""Small host-side helpers shared by every layer above the kernels."""

from __future__ import annotations

import os
import time
import warnings
from pathlib import Path

import numpy as np

COMPILE_CACHE_ENV = "JAXZMS_COMPILE_CACHE"
"""Folder of JAX's persistent compilation cache (default ~/.cache/jaxzms/xla; `off` disables
it), read by `enable_compile_cache` and the CLI."""


def next_pow2(x: int) -> int:
    """Smallest power of two >= x (1 for x <= 1): capacities, so each compiles once."""
    return 1 << max(0, int(x) - 1).bit_length()


def compiled_once(cache: dict, key, jitted, *args):
    """(`jitted` lowered and compiled for `args` (arrays or ShapeDtypeStructs), compile seconds,
    0 when `key` was compiled before). JAX does not cache `lower().compile()`, so without this
    equal shapes would compile again."""
    if key in cache:
        return cache[key], 0.0
    t0 = time.perf_counter()
    cache[key] = jitted.lower(*args).compile()
    return cache[key], time.perf_counter() - t0


def enable_compile_cache(path=None, *, min_compile_time_s: float = 0.5) -> str | None:
    """Turn on JAX's persistent compilation cache, as the CLI does, in one call: a later
    process with the same shapes loads its compiled kernels instead of compiling them again
    (`rank_grasps`' first call: seconds, not tens of seconds). Call it before the first jit.

    Args:
      path: cache folder; default `$JAXZMS_COMPILE_CACHE`, else ~/.cache/jaxzms/xla
        (`off` there disables it). A folder already set in JAX's own config is kept.
      min_compile_time_s: compiles shorter than this are not stored.

    Returns:
      The folder in use, or None where the cache is off.
    """
    import jax

    if jax.config.jax_compilation_cache_dir:
        return jax.config.jax_compilation_cache_dir
    folder = str(path) if path is not None else os.environ.get(
        COMPILE_CACHE_ENV, str(Path.home() / ".cache" / "jaxzms" / "xla"))
    if folder.lower() == "off":
        return None
    jax.config.update("jax_compilation_cache_dir", folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_time_s))
    return folder


class UnitsWarning(UserWarning):
    """A cloud or parameter whose size suggests other units or another frame than jaxzms's
    (metres; z up with the bench top at `bench_z` for grasping)."""


MAX_EXTENT_M = 20.0
"""A cloud wider than this (metres) is taken for one in millimetres: a tabletop workcell spans
~2 m, a soda can in millimetres 122 'm'."""

BELOW_BENCH_M = 0.005
"""Points further than this below the bench top count as below the bench."""


def implausible(points, *, valid=None, radius=None, voxel_size=None, bench_z=None) -> list[str]:
    """What looks wrong with a cloud's units or frame (empty if nothing), each naming the likely
    cause: wider than `MAX_EXTENT_M` (millimetres?), a radius or voxel larger than the cloud
    (every ball or voxel holds it all), or most of it below the bench top `bench_z`.

    Args:
      points: (N, 3) array-like, metres; NaN / inf rows and rows off `valid` are ignored.
      radius, voxel_size, bench_z: optional values to check against the cloud, metres.
    """
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    use = np.all(np.isfinite(pts), axis=1)
    if valid is not None:
        use &= np.asarray(valid, bool).reshape(-1)
    pts = pts[use]
    if len(pts) < 2:
        return []
    extent = float(np.max(pts.max(0) - pts.min(0)))
    found = []
    if extent > MAX_EXTENT_M:
        found.append(f"the cloud spans {extent:.4g} m, more than a workcell: jaxzms works in metres; "
                     "is it in millimetres? (scale it by 0.001)")
    for name, value, what in (("radius", radius, "ball"), ("voxel_size", voxel_size, "voxel")):
        if value is not None and 0 < extent < float(value):
            found.append(f"{name} {float(value):g} m is larger than the cloud ({extent:.4g} m across): "
                         f"every {what} holds the whole cloud; is {name} in millimetres, or the cloud "
                         "in other units?")
    if bench_z is not None:
        below = float(np.mean(pts[:, 2] < bench_z - BELOW_BENCH_M))
        if below > 0.5:
            found.append(f"{below:.0%} of the cloud lies below the bench top (z < {bench_z:g} m): grasp "
                         "ranking wants the cloud in a frame with z up and the bench top at z = bench_z "
                         "(base_link for jaxzms scans); is it in the camera frame, or z down?")
    return found


def warn_implausible(points, *, stacklevel: int = 3, **checks) -> None:
    """`warnings.warn` (`UnitsWarning`) each finding of `implausible(points, **checks)`."""
    for text in implausible(points, **checks):
        warnings.warn(text, UnitsWarning, stacklevel=stacklevel)


__all__ = [
    "BELOW_BENCH_M", "COMPILE_CACHE_ENV", "MAX_EXTENT_M", "UnitsWarning", "compiled_once",
    "enable_compile_cache", "implausible", "next_pow2", "warn_implausible"
]
