"""The gripper against the sensed points: the volume its fingers sweep from the pre-grasp opening
to the contact, the palm, the bench and the approach's tilt, for LoCoMo's candidates and every
grasp type's shared feasibility test (fixed shapes, chunked maps, jit and vmap). Every `params`
is a `jaxzms.kernels.locomo.LocomoParams` (static)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxzms.kernels.cellgrid import inverse_permutation
from jaxzms.kernels.checks import float32_kernel
from jaxzms.kernels.pad_scores import PairFrames, local_offsets


@float32_kernel
def pad_reach(params) -> float:
    """Farthest a point under a pad can lie from the pad centre."""
    g = params.gripper
    return float(
        ((g.pad_width / 2) ** 2 + (g.pad_height / 2) ** 2 + (params.contact_depth + params.clearance) ** 2)
        ** 0.5
    )


def _box_min_z(cz, kx, ky, kz, lo, hi):
    """Lowest world z over a local box [lo, hi] (3-tuples) given the local axes' z components."""
    out = cz
    for k, low, high in ((kx, lo[0], hi[0]), (ky, lo[1], hi[1]), (kz, lo[2], hi[2])):
        out = out + jnp.minimum(k * low, k * high)
    return out


def _hits(x, ly, lz, w, outer, params):
    """Collision points in a finger's swept box or the palm, given |local x|, local y, z."""
    g = params.gripper
    hw, hh, clr = g.pad_width / 2, g.pad_height / 2, params.clearance
    px, py, pz = g.palm_size[0] / 2, g.palm_size[1] / 2, g.palm_size[2]
    finger = (
        (x >= w / 2 + clr)
        & (x <= outer)
        & (jnp.abs(ly) <= hw + clr)
        & (lz >= -g.finger_length)
        & (lz <= hh + clr)
    )
    palm = (x <= px) & (jnp.abs(ly) <= py) & (lz <= -g.finger_length + clr) & (lz >= -g.finger_length - pz)
    return finger | palm


def _outer(w, params):
    """Outer face of a finger's swept box: the pre-grasp opening plus the finger."""
    g = params.gripper
    return jnp.minimum(w / 2 + params.open_margin, g.stroke / 2) + g.finger_thickness


@float32_kernel
def candidate_collisions(collision, collision_valid, centre, rotation, width, params):
    """(K,) bool: the fingers' swept boxes or the palm of each candidate meet a collision point.

    The same test `score_grasps` applies, for any K candidates (e.g. only the best-scored, when
    the collision test is left out of `score_grasps`)."""
    col = jnp.where(collision_valid[:, None], collision, 0.0)

    def chunk_hits(c, rot, w):  # (C, 3), (C, 3, 3), (C,)
        # The cloud in every candidate's frame by one (Nc, 3) x (3, 3C) product.
        c_n = rot.shape[0]
        loc = (col @ jnp.transpose(rot, (1, 0, 2)).reshape(3, 3 * c_n)).reshape(-1, c_n, 3)
        loc = loc - jnp.einsum("ci,cij->cj", c, rot)[None]  # (Nc, C, 3)
        hit = _hits(jnp.abs(loc[..., 0]), loc[..., 1], loc[..., 2], w[None], _outer(w, params)[None], params)
        return jnp.any(hit & collision_valid[:, None], axis=0)

    return map_chunks(chunk_hits, (centre, rotation, width), max(1, min(16, centre.shape[0])))


def map_chunks(fn, args, chunk: int):
    """`fn(*chunk_args)` over consecutive chunks of `chunk` rows of every array in `args` (the
    last chunk padded with zeros) under `lax.map`; its outputs (an array or a tuple of them)
    come back with one row per input row."""
    m = args[0].shape[0]
    pad = (-m) % chunk

    def split(v):
        return jnp.pad(v, [(0, pad)] + [(0, 0)] * (v.ndim - 1)).reshape(-1, chunk, *v.shape[1:])

    outs = jax.lax.map(lambda xs: fn(*xs), tuple(split(v) for v in args))
    return jax.tree.map(lambda o: o.reshape(-1, *o.shape[2:])[:m], outs)


def map_valid_first(fn, skip, args, ok, chunk: int):
    """`fn` over chunks of rows of `args`, valid rows (`ok`) first, skipping chunks without any.

    Rows are stably sorted valid-first, cut into chunks of `chunk` (padded), and each chunk runs
    `fn(*chunk_args)` under `lax.cond`, or `skip(*chunk_args)` (cheap, the values `fn` gives
    invalid rows) when none of its rows is valid; outputs come back in the rows' order. On CPU
    the skipped chunks cost nothing; under vmap (cond becomes select) both run, as before.
    """
    order = jnp.argsort(~ok, stable=True)

    def one(chunk_ok, *chunk_args):  # padding rows are not ok
        return jax.lax.cond(jnp.any(chunk_ok), fn, skip, *chunk_args)

    outs = map_chunks(one, (ok[order], *(v[order] for v in args)), chunk)
    inverse = inverse_permutation(order)
    return tuple(o[inverse] for o in outs)


@float32_kernel
def swept_collisions(col, f: PairFrames, cos, sin, params, shift=0.0):
    """(C, R) bool: a finger's swept box or the palm meets a point of `col` (Nc, 3; +inf rows are
    no points), each candidate drawn back by `shift` (C, R) along its approach."""
    x, ly, lz = local_offsets(f, cos, sin, col[None] - f.centre[:, None])
    lz = lz + jnp.asarray(shift)[..., None] if jnp.ndim(shift) else lz + shift
    w = f.width[:, None, None]
    hits = _hits(jnp.abs(x), ly, lz, w, _outer(f.width, params)[:, None, None], params)
    return jnp.any(hits, axis=-1)


@float32_kernel
def lowest_point(f: PairFrames, yax, zax, params):
    """(C, R) lowest height of the open fingers' boxes and the palm of each candidate."""
    g = params.gripper
    hw, hh = g.pad_width / 2, g.pad_height / 2
    px, py, pz = g.palm_size[0] / 2, g.palm_size[1] / 2, g.palm_size[2]
    kx, ky, kz = f.axis[:, None, 2], yax[..., 2], zax[..., 2]
    cz = f.centre[:, None, 2]
    o = _outer(f.width, params)[:, None]
    fmin = _box_min_z(cz, kx, ky, kz, (-o, -hw, -g.finger_length), (o, hw, hh))
    pmin = _box_min_z(cz, kx, ky, kz, (-px, -py, -g.finger_length - pz), (px, py, -g.finger_length))
    return jnp.minimum(fmin, pmin)


@float32_kernel
def tip_shift(lowest, zax, params):
    """((C, R) the draw-back along the approach that lifts a candidate's lowest point to
    `tip_clearance` above the bench (0 where it clears the bench already, or `fingertip` is
    off), (C, R) whether that shift keeps the contact on the pads)."""
    if not params.fingertip:
        return jnp.zeros_like(lowest), jnp.zeros(lowest.shape, bool)
    hh = params.gripper.pad_height / 2
    low = lowest < params.bench_z + params.clearance
    rise = -zax[..., 2]  # height gained per metre drawn back (the approach points down)
    need = (params.bench_z + params.tip_clearance - lowest) / jnp.maximum(rise, 1e-6)
    limit = hh - params.tip_contact
    ok = low & (rise > 1e-3) & (need <= limit)
    return jnp.where(ok, need, 0.0), ok


@float32_kernel
def bench_and_tilt(f: PairFrames, yax, zax, params):
    """((C, R) the fingers or the palm reach below the bench top plus clearance, (C, R) the
    approach is more than max_tilt from straight down)."""
    bench = lowest_point(f, yax, zax, params) < params.bench_z + params.clearance
    tilt = zax[..., 2] > -jnp.cos(jnp.float32(params.max_tilt)) + 1e-6
    return bench, tilt


__all__ = [
    "bench_and_tilt", "candidate_collisions", "lowest_point", "map_chunks", "map_valid_first",
    "pad_reach", "swept_collisions", "tip_shift"
]
