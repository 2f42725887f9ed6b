"""Argument checks shared by the kernels.

They run on shapes, dtypes and Python scalars only, so they work on tracers under jit and vmap
(a traced radius cannot be checked at trace time: `traced_parameter` has the kernel flag it,
`Overflow.INVALID_PARAMETER`, and return NaN where it is not finite and > 0).
"""

from __future__ import annotations

import functools
import numbers

import jax
import jax.numpy as jnp
import numpy as np


def _array_like(name: str, value, dtype=None):
    """`value` itself if it is an array (NumPy, JAX, a tracer), else `np.asarray(value, dtype)`
    (a nested list or tuple), with a one-line ValueError for what NumPy cannot make an array."""
    if hasattr(value, "dtype") and hasattr(value, "shape"):
        return value
    try:
        return np.asarray(value, dtype=dtype)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers, got a {type(value).__name__} that is "
                         "ragged or not numeric") from None


def points_array(name: str, points, *, batch_ok: bool = True) -> jax.Array:
    """Check `points` is (..., N, 3) floating and return it as a float32 array.

    Arrays keep their dtype check (integer arrays are refused); nested lists and tuples of
    numbers are accepted as float32, as `jaxzms.zms` accepts array-likes."""
    points = _array_like(name, points, np.float32)
    shape = np.shape(points)
    if len(shape) < 2 or shape[-1] != 3 or (not batch_ok and len(shape) != 2):
        want = "(..., N, 3)" if batch_ok else "(N, 3)"
        raise ValueError(f"{name} must have shape {want}, got {shape}")
    float_dtype(name, jnp.result_type(points))
    return jnp.asarray(points, jnp.float32)


def float_dtype(name: str, dtype) -> None:
    """ValueError unless `dtype` is a float type at least as wide as float32: integers are
    refused, and so are float16 and bfloat16, whose coordinates are spaced ~1 mm apart at 1 m
    (the balls and voxels they give are not the cloud's)."""
    if not jnp.issubdtype(dtype, jnp.floating):  # (bfloat16 is kind "V" to NumPy, floating here)
        raise ValueError(f"{name} must be a floating-point array, got dtype {dtype}")
    if jnp.finfo(dtype).nmant < jnp.finfo(jnp.float32).nmant:
        raise ValueError(f"points of dtype {np.dtype(dtype).name} are too coarse (spaced "
                         f"{float(jnp.finfo(dtype).eps):.0e} x |x| apart, ~1 mm at 1 m): pass float32 "
                         "or float64 (points.astype(np.float32))")


def valid_mask(name: str, valid, shape: tuple[int, ...]) -> jax.Array | None:
    """Check an optional boolean mask of the given shape."""
    if valid is None:
        return None
    valid = _array_like(name, valid)
    if np.shape(valid) != shape:
        raise ValueError(f"{name} must have shape {shape}, got {np.shape(valid)}")
    if jnp.result_type(valid) != jnp.bool_:
        raise ValueError(f"{name} must be a bool array, got dtype {jnp.result_type(valid)}")
    return jnp.asarray(valid)


def positive(name: str, value) -> None:
    """Raise ValueError unless a concrete `value` is finite and > 0 (tracers pass)."""
    at_least(name, value, 0.0, strict=True)


def at_least(name: str, value, low: float = 0.0, *, strict: bool = False) -> None:
    """Raise ValueError unless a concrete `value` (scalar or array, all of it) is finite and
    >= low (> low if `strict`); tracers pass."""
    if isinstance(value, jax.core.Tracer):
        return
    if isinstance(value, (str, bytes)):
        raise ValueError(f"{name} must be a number, got the string {value!r}")
    arr = np.asarray(value, dtype=float)
    ok = arr > low if strict else arr >= low
    if arr.size == 0 or not np.all(np.isfinite(arr)) or not np.all(ok):
        raise ValueError(f"{name} must be finite and {'>' if strict else '>='} {low:g}, got {value!r}")


def traced_parameter(value, safe: float = 1.0):
    """A leaf or radius the kernel may only see traced: (the value to compute with, () bool
    `invalid` or None).

    A concrete value is returned as it is with None (`positive` checked it up front). A traced
    one cannot be checked at trace time: where it is not finite and > 0 the kernel computes with
    `safe` instead (so its walk and grid see sane numbers) and must make its outputs NaN and set
    `Overflow.INVALID_PARAMETER` where `invalid` holds: no plausible result from a bad parameter.
    """
    if not isinstance(value, jax.core.Tracer):
        return value, None
    v = jnp.asarray(value, jnp.float32)
    invalid = ~(jnp.isfinite(v) & (v > 0))
    return jnp.where(invalid, jnp.float32(safe), v), invalid


def float32_tracing():
    """A context in which JAX traces with `jax_enable_x64` off: Python ints and floats are int32
    and float32 there, as the walks' integer arithmetic (`lax.div`, loop carries) and their
    float32 kernels need, whatever the caller's mode."""
    if hasattr(jax, "enable_x64"):
        return jax.enable_x64(False)
    from jax.experimental import disable_x64  # older JAX

    return disable_x64()


def float32_kernel(fn):
    """`fn` traced in `float32_tracing()` when the caller has `jax_enable_x64` on (a kernel that
    computes in float32 by design: its results are float32 in either mode)."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        if not jax.config.jax_enable_x64:
            return fn(*args, **kwargs)
        with float32_tracing():
            return fn(*args, **kwargs)

    return wrapper


PRECISION_FRACTION = 1e-3
"""The most float32 coordinate spacing (|x|_max 2^-23, within 2x of the true ulp) a kernel calls
exact, as a fraction of its rho or leaf: at rho 4 mm, clouds within ~33 m of the origin; past it
membership decisions shift by more than 0.1 % of rho (`Overflow.PRECISION`)."""


def imprecise_rows(points, use, scale) -> jax.Array:
    """(N,) bool: used rows whose float32 coordinate spacing exceeds `PRECISION_FRACTION` x
    `scale` (rho or leaf, metres; may be traced)."""
    spacing = jnp.max(jnp.abs(points), axis=-1) * jnp.float32(2.0**-23)
    return use & (spacing > PRECISION_FRACTION * jnp.asarray(scale, jnp.float32))


def capacity(name: str, value) -> int:
    """A static positive integer capacity."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} must be a positive int, got {value!r}")
    return int(value)


def finite_rows(points: jax.Array) -> jax.Array:
    """(..., N) True where all three coordinates are finite."""
    return jnp.all(jnp.isfinite(points), axis=-1)


def cloud_arguments(points, radius, valid, cell_capacity):
    """The shared checks of the ball kernels: (points (N, 3) float32 with unusable rows zeroed,
    use (N,) bool: finite and in `valid`, cell_capacity int)."""
    points = points_array("points", points, batch_ok=False)
    positive("radius", radius)
    if np.ndim(radius) != 0:
        raise ValueError(f"radius must be a scalar, got shape {np.shape(radius)} (a sweep over radii: "
                         "jax.vmap over them)")
    cell_capacity = capacity("cell_capacity", cell_capacity)
    n = points.shape[0]
    valid = valid_mask("valid", valid, (n,))
    use = finite_rows(points) if valid is None else valid & finite_rows(points)
    return jnp.where(use[:, None], points, 0.0), use, cell_capacity


def renamed_capacity(cell_capacity: int, max_nn: int | None) -> int:
    """`cell_capacity`, or the deprecated `max_nn` where a caller still passes it (with a
    DeprecationWarning: Open3D's `max_nn` caps neighbours, ours bounds points per cell)."""
    if max_nn is None:
        return cell_capacity
    import warnings

    warnings.warn("max_nn is now cell_capacity (the most points scanned per grid cell)",
                  DeprecationWarning, stacklevel=3)
    return max_nn


__all__ = [
    "PRECISION_FRACTION", "at_least", "capacity", "cloud_arguments", "finite_rows", "float32_kernel",
    "float32_tracing", "float_dtype", "imprecise_rows", "points_array", "positive", "renamed_capacity",
    "traced_parameter", "valid_mask"
]
