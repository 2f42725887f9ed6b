"""Small host-side helpers shared by every layer above the kernels."""

from __future__ import annotations

import time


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
