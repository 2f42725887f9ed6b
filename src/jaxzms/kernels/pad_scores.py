"""LoCoMo's pad contact scores (thesis eq. 2.5-2.9) for candidate frames and for any given pose:
`pad_contact_scores` (C_i of one finger over its gathered neighbourhood, the ranking kernel's
inner step), `pose_scores` (R of K poses over the whole cloud, differentiable) and the soft
pad windows (`soft_window`) that give R a gradient with respect to the pose. `kernels.locomo`
re-exports all of them.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxzms.kernels.checks import at_least, float32_kernel

LocomoParams = Any
"""`kernels.locomo.LocomoParams` (which imports this module: named here for the annotations)."""


class PairFrames(NamedTuple):
    """A chunk of C point pairs' frames (`_pair_frames`), the rotations' cos / sin apart.

    Attributes:
      centre: (C, 3); axis: (C, 3) closing axis; width: (C,); u0, u1: (C, 3) the most downward
      approach and axis x u0 (rotation theta gives z = cos u0 + sin u1, y = sin u0 - cos u1).
    """

    centre: jax.Array
    axis: jax.Array
    width: jax.Array
    u0: jax.Array
    u1: jax.Array


def local_offsets(f: PairFrames, cos, sin, d):
    """Offsets d (C, K, 3) from each pair's centre in its frames: x (C, 1, K), y, z (C, R, K)."""
    x = jnp.sum(d * f.axis[:, None], -1)[:, None]
    pu = jnp.sum(d * f.u0[:, None], -1)[:, None]
    pv = jnp.sum(d * f.u1[:, None], -1)[:, None]
    return (
        x,
        sin[None, :, None] * pu - cos[None, :, None] * pv,
        cos[None, :, None] * pu + sin[None, :, None] * pv,
    )


@float32_kernel
def pad_contact_scores(
    q, s_obj, f: PairFrames, yax, zax, cos, sin, pad_shift, finger: int, sigma_inv, params: LocomoParams,
    shift=0.0, softness: float = 0.0,
):
    """C_i of eq. 2.8 for one finger over its gathered neighbourhood.

    Args:
      q: (C, K, 3) gathered cloud points minus the pair's centre (+inf rows: none);
        s_obj: (C, K, 3) their ZMS.
      finger: 0 (pad plane at x = -w/2, facing +x) or 1 (x = +w/2, facing -x).
      pad_shift: (2, ny, nz, 3) the pads' ZMS in the gripper frame.
      shift: (C, R) each candidate's draw-back along its approach (`tip_shift`), m.
      softness: 0 (eq. 2.8's hard window), or a length in metres: each point then weighs
        `soft_window` of its signed distances inside the window's four faces, and C_i is the
        weighted mean (smooth in the pose; the count of points under the pad stays hard).

    Returns:
      (C_i (C, R) float32, points under the pad (C, R) int32).
    """
    g = params.gripper
    hw, hh = g.pad_width / 2, g.pad_height / 2
    ny, nz = pad_shift.shape[1:3]
    sign = 1.0 if finger else -1.0
    qx, qy, qz = local_offsets(f, cos, sin, q)
    qz = qz + jnp.asarray(shift)[..., None] if jnp.ndim(shift) else qz + shift
    depth_in = sign * (sign * f.width[:, None, None] / 2 - qx)  # > 0 in front of the pad
    under = (
        (jnp.abs(qy) <= hw)
        & (jnp.abs(qz) <= hh)
        & (depth_in >= -params.clearance)
        & (depth_in <= params.contact_depth)
        & jnp.isfinite(qx)
    )
    iy = jnp.clip(jnp.floor((qy + hw) / (2 * hw) * ny).astype(jnp.int32), 0, ny - 1)
    iz = jnp.clip(jnp.floor((qz + hh) / (2 * hh) * nz).astype(jnp.int32), 0, nz - 1)
    nf = pad_shift[finger][iy, iz]  # (C, R, K, 3) gripper frame
    nf_world = (
        nf[..., 0:1] * f.axis[:, None, None] + nf[..., 1:2] * yax[:, :, None] + nf[..., 2:3] * zax[:, :, None]
    )
    eps = s_obj[:, None] - nf_world
    c_rho = jnp.exp(-0.5 * jnp.einsum("...i,ij,...j->...", eps, sigma_inv, eps))
    cnt = jnp.sum(under, axis=-1)
    if softness:
        inside = (hw - jnp.abs(qy), hh - jnp.abs(qz), depth_in + params.clearance,
                  params.contact_depth - depth_in)
        w = jnp.where(jnp.isfinite(qx), soft_window(inside, softness), 0.0)
        return jnp.sum(w * c_rho, -1) / jnp.maximum(jnp.sum(w, -1), 1e-12), cnt.astype(jnp.int32)
    return jnp.sum(jnp.where(under, c_rho, 0.0), -1) / jnp.maximum(cnt, 1), cnt.astype(jnp.int32)


def soft_window(inside, softness: float):
    """Product of logistic sigmoids of signed distances inside a window's faces (a tuple of
    arrays, > 0 inside) over `softness` (m): 1 deep inside, 1/2^k on k faces, -> the hard
    window's indicator as softness -> 0. Infinite distances give weight 0 without NaN in the
    value, but a gradient through them is NaN: give far rows a large finite offset instead, as
    `pose_scores` does."""
    w = 1.0
    for d in inside:
        w = w * jax.nn.sigmoid(jnp.where(jnp.isfinite(d), d, -1.0) / softness)
    return w


def _check_pose_arguments(points, shift, valid, centre, rotation, width, pad_shift, sigma_inv, softness):
    """`pose_scores`' arguments checked on their shapes and its static softness."""
    if isinstance(softness, jax.core.Tracer):
        raise ValueError("softness must be a static Python float (it picks hard or soft windows); "
                         "got a traced value: pass it outside jit / vmap (functools.partial)")
    at_least("softness", softness)
    n = np.shape(points)[0] if np.ndim(points) == 2 else None
    if np.ndim(points) != 2 or np.shape(points)[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {np.shape(points)}")
    if np.shape(shift) != (n, 3):
        raise ValueError(f"shift must have shape ({n}, 3) like points, got {np.shape(shift)}")
    if np.shape(valid) != (n,):
        raise ValueError(f"valid must have shape ({n},), got {np.shape(valid)}")
    k = np.shape(centre)[0] if np.ndim(centre) == 2 else None
    if np.ndim(centre) != 2 or np.shape(centre)[1] != 3:
        raise ValueError(f"centre must have shape (K, 3), got {np.shape(centre)} (one pose: centre[None])")
    if np.shape(rotation) != (k, 3, 3):
        raise ValueError(f"rotation must have shape ({k}, 3, 3), got {np.shape(rotation)} "
                         "(one pose: rotation[None])")
    if np.shape(width) != (k,):
        hint = " (one pose: width[None])" if np.ndim(width) == 0 else ""
        raise ValueError(f"width must have shape ({k},), got {np.shape(width)}{hint}")
    if not isinstance(width, jax.core.Tracer):
        at_least("width", width, 0.0, strict=True)  # pad-to-pad distances
    if not isinstance(centre, jax.core.Tracer) and not np.all(np.isfinite(np.asarray(centre))):
        raise ValueError("centre must be finite (a NaN pose has no score)")
    if np.ndim(pad_shift) != 4 or np.shape(pad_shift)[0] != 2 or np.shape(pad_shift)[-1] != 3:
        raise ValueError(f"pad_shift must have shape (2, ny, nz, 3), got {np.shape(pad_shift)}")
    if np.shape(sigma_inv) != (3, 3):
        raise ValueError(f"sigma_inv must have shape (3, 3), got {np.shape(sigma_inv)}")


@float32_kernel
def pose_scores(points, shift, valid, centre, rotation, width, pad_shift, sigma_inv, params: LocomoParams,
                softness: float = 0.0):
    """LoCoMo's contact score R (eq. 2.9) of K given grasp poses, differentiable.

    The scores of `score_grasps` (`pad_contact_scores` for each pad, R = C_1^w1 C_2^w2, times
    the centroid weight if `params.centroid_sigma`), for any poses and without the feasibility
    tests: use it to take gradients of the score. Reverse and forward mode work with respect to
    `shift`, and so, through `zero_moment_shift`, to the points (as PyTorch3D's ball_query, the
    discrete choices are held fixed: which points lie under each pad, which pad sample each
    meets, and the ZMS balls), and with respect to `rotation` (through the pads' own ZMS turned
    into the cloud's frame: zero for flat pads) and `centre` (only through the centroid weight).
    With the hard pad windows of eq. 2.8, moving a pose changes the score only by points
    entering or leaving a window, which has no derivative: for flat pads and no centroid weight
    the gradient with respect to the pose is zero almost everywhere. With `softness` > 0 the
    windows are soft (`soft_window`): each point weighs how far inside the pad's window it
    lies, so the score moves smoothly with the pose, and its gradient with respect to
    `centre` and `rotation` says where the contacts get better (`grasping.rerankers.refine`).

    Args:
      points: (N, 3) cloud, metres; shift: (N, 3) its ZMS; valid: (N,) bool.
      centre: (K, 3) grasp centres; rotation: (K, 3, 3) columns x (closing axis), y, z
        (approach), as `Grasps.rotation`; width: (K,) pad-to-pad distance, metres.
      pad_shift: (2, ny, nz, 3) the pads' ZMS in the gripper frame; sigma_inv: (3, 3).
      params: static `LocomoParams` (gripper, contact_depth, clearance, weights, min_contacts,
        centroid_sigma).
      softness: static; 0 for eq. 2.8's hard windows, else the soft windows' length scale, m.

    Returns:
      (score (K,) float32, 0 where a pad has fewer than `min_contacts` points under it;
      contact (K, 2) C_1, C_2; contacts (K, 2) int32 points under each pad). Memory K x N.

    Raises:
      ValueError: softness traced, negative or not finite; shapes that do not match the above.
    """
    _check_pose_arguments(points, shift, valid, centre, rotation, width, pad_shift, sigma_inv, softness)
    f = PairFrames(centre, rotation[..., 0], width, rotation[..., 2], -rotation[..., 1])
    cos, sin = jnp.ones((1,), jnp.float32), jnp.zeros((1,), jnp.float32)
    yax, zax = rotation[:, None, :, 1], rotation[:, None, :, 2]
    far = 1e3 if softness else jnp.inf  # soft windows: finite, so no NaN reaches a gradient
    q = jnp.where(valid[:, None], points, far)[None] - centre[:, None]
    s_obj = jnp.broadcast_to(shift[None], q.shape)
    pads = jnp.asarray(pad_shift, jnp.float32)
    c1, n1, c2, n2 = (v for finger in (0, 1) for v in pad_contact_scores(
        q, s_obj, f, yax, zax, cos, sin, pads, finger, sigma_inv, params, softness=softness))
    contact = jnp.concatenate([c1, c2], -1)  # (K, 2)
    ok = (jnp.minimum(n1, n2)[:, 0] >= params.min_contacts) & jnp.all(contact > 0, -1)
    safe = jnp.where(ok[:, None], contact, 1.0)  # no derivative of x^w at 0
    score = jnp.power(safe[:, 0], params.weights[0]) * jnp.power(safe[:, 1], params.weights[1])
    if params.centroid_sigma is not None:
        centroid = jnp.sum(jnp.where(valid[:, None], points, 0.0), 0) / jnp.maximum(jnp.sum(valid), 1)
        score = score * jnp.exp(-0.5 * jnp.sum((centre - centroid) ** 2, -1) / params.centroid_sigma**2)
    return jnp.where(ok, score, 0.0), contact, jnp.concatenate([n1, n2], -1)


__all__ = [
    "PairFrames", "pad_contact_scores", "pose_scores", "soft_window"
]
