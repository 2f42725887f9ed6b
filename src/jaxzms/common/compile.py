"""Compiling once: capacities rounded to powers of two, lowered programs kept, and JAX's persistent
compilation cache."""

from __future__ import annotations

import os
import time
from pathlib import Path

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


__all__ = ["COMPILE_CACHE_ENV", "compiled_once", "enable_compile_cache", "next_pow2"]
