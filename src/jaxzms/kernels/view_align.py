"""Register depth views to each other in the bench plane: x, y and yaw, the part of each view's
pose error that the bench cannot show (`kernels.bench` corrects tilt and height).

    depth (V, H, W) + poses (V, 4, 4), already bench-aligned
      -> each view's pixels above the bench, deprojected, a spread subset, into base_link
      -> every ordered pair (u, v): Gauss-Newton on (dx, dy, dyaw) about a common pivot
         minimising sum_i w_i sdf_u(T p_i)^2 over view v's points, where sdf_u is view u's own
         projective signed distance, sub-pixel (`sample_view`: `kernels.tsdf.view_sdf`'s
         measure with the depth interpolated in inverse depth): point-to-surface ICP against
         one view's distance field (Bylow et al. 2013), Huber weights w_i, the field's
         gradient as the normal                                              `align_to_field`
      -> a pose graph: unknown errors x_v, each pair's correction c_uv a measurement of
         x_u - x_v with its information H_uv (the solve's normal matrix); the linear least
         squares sum (x_u - x_v - c_uv)^T H_uv (x_u - x_v - c_uv) plus a zero-mean prior,
         with sum x_v = 0 over the measured views (x, y
         and yaw have no absolute reference here: the best estimate of the true frame is the
         mean of the views)                                                  `solve_pose_graph`
      -> each view corrected by -x_v; the whole repeated `rounds` times for the linearisation
                                                                             `register_views`

Why pairs and a graph, not each view against the fusion of all: on a ring of views each wall
of a part is seen by two or three neighbouring views, so the fused model holds a wall where
those few views put it, and a view aligned to it inherits their error (measured on tuning
parts with the D435 preset's pose error: the views' x, y spread fell only from 2.2 to ~1 mm that
way, and aligned to the fusion of the others they overshot). Pairwise each measurement
compares two views alone and the graph solves for all of them at once: 2.2 mm -> 0.5-1.0 mm on
parts of 4-6 cm, ~1.7 mm on a 3.6 cm part; exact poses move by 0.1-0.3 mm.

Known limit: the pairs' fields are one view's projective distances, biased where a cell of
four pixels straddles an edge and wherever the pair sees a wall from behind or hidden (no
visibility test). On an idealised turned box (flat walls, exact depth, a coarse 160 x 120
camera) exact poses move by 1.3-3 mm; normal-compatibility gating from the views' own depth
normals removed that on the box but rejected nearly every point of a D435's noisy depth, so it
is not used.

Pure JAX on fixed shapes (the point capacity, rounds and iterations are static), vmapped over
the V (V - 1) pairs.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxzms.kernels.camera import Intrinsics, deproject_depth, transform_points
from jaxzms.kernels.checks import float32_kernel
from jaxzms.kernels.occupancy import Grid
from jaxzms.kernels.tsdf import TsdfVolume

__all__ = ["ViewAlignment", "align_to_field", "planar_transform", "register_views", "sample_view",
           "sample_volume", "solve_pose_graph", "subsample"]


class ViewAlignment(NamedTuple):
    """Per-view result of `register_views` (leading axis: views).

    Attributes:
      correction: (V, 3) float32 (dx, dy, dyaw) applied to each view in total, metres and
        radians, about `pivot` (they sum to ~0 over the views).
      pivot: (3,) float32 the common pivot, base_link (the mean of the views' object points).
      points: (V,) int32 object points of each view (at most `max_points`).
      pairs: (V, V) int32 points of view v (column) on view u's surface (row) in the last
        round's pair solves (0 on the diagonal and for pairs that did not count).
      rms_before: (V,) float32 RMS sdf of each view's points against the other views' fields
        under the input poses, metres (pairs pooled).
      rms_after: (V,) float32 the same at the last round's pair solutions (each pair's own
        correction, before the pose graph combines them).
    """

    correction: jax.Array
    pivot: jax.Array
    points: jax.Array
    pairs: jax.Array
    rms_before: jax.Array
    rms_after: jax.Array


def sample_volume(volume: TsdfVolume, grid: Grid, points, *, min_weight: float = 1.5):
    """Trilinear sdf and its gradient at points, where a fused volume holds a surface there.

    Args:
      volume: a fused volume over `grid`.
      points: (N, 3) float32, the grid's frame, metres.
      min_weight: each of the cell's 8 voxel centres needs more weight than this.

    Returns:
      (sdf (N,) metres, gradient (N, 3) of the trilinear interpolant, ok (N,) bool: inside the
       grid's centres and every corner observed); sdf and gradient are 0 where not ok.
    """
    t, wt = jnp.asarray(volume.tsdf, jnp.float32), jnp.asarray(volume.weight, jnp.float32)
    p = jnp.asarray(points, jnp.float32)
    shape = jnp.array(grid.shape)
    f = (p - jnp.asarray(grid.origin, jnp.float32)) / grid.voxel - 0.5  # in voxel-centre units
    i0 = jnp.floor(f).astype(jnp.int32)
    inside = jnp.all((i0 >= 0) & (i0 + 1 < shape), axis=-1)
    i0 = jnp.clip(i0, 0, shape - 2)
    u = jnp.clip(f - i0, 0.0, 1.0)
    sdf = jnp.zeros(p.shape[0], jnp.float32)
    grad = jnp.zeros_like(p)
    ok = inside
    for corner in range(8):
        c = jnp.array([(corner >> 2) & 1, (corner >> 1) & 1, corner & 1])
        i = i0 + c
        value = t[i[:, 0], i[:, 1], i[:, 2]]
        ok = ok & (wt[i[:, 0], i[:, 1], i[:, 2]] > min_weight)
        lerp = jnp.where(c == 1, u, 1.0 - u)  # (N, 3) factor per axis
        sdf = sdf + value * jnp.prod(lerp, -1)
        sign = jnp.where(c == 1, 1.0, -1.0)
        for a in range(3):
            others = jnp.prod(jnp.where(jnp.arange(3) == a, 1.0, lerp), -1)
            grad = grad.at[:, a].add(value * sign[a] * others / grid.voxel)
    return jnp.where(ok, sdf, 0.0), jnp.where(ok[:, None], grad, 0.0), ok


def sample_view(depth, pose, intrinsics: Intrinsics, points, *, trunc: float, depth_min: float = 0.2,
                depth_max: float = 10.0, jump: float | None = None):
    """One view's projective signed distance and its gradient at points, sub-pixel: s(p) =
    D(u, v) - z_cam(p), D the depth at p's projection (u, v) interpolated bilinearly in inverse
    depth (exact across a plane, whose 1/z is linear in the pixel coordinates; depth itself is
    not, and a bilinear depth bulges out by a fraction of a millimetre on an oblique wall), the
    gradient exact (autodiff of the interpolant): as `kernels.tsdf.view_sdf` measures a voxel,
    but continuous in p (a nearest pixel's value jumps by the depth's slope across a pixel,
    ~1 mm on an oblique wall at 0.4 m, and would bias a fine alignment).

    Args:
      depth: (H, W) the view's z-depth, metres; pose: (4, 4) its optical -> points' frame pose.
      intrinsics: of (H, W).
      points: (N, 3) float32.
      trunc: values below -trunc are behind the surface: not ok; above +trunc clipped.
      depth_min, depth_max: the valid depth range (others: no measurement).
      jump: the 4 pixels' depths must lie within this of each other (default trunc): a cell
        across a depth discontinuity is no surface.

    Returns:
      (sdf (N,), gradient (N, 3), ok (N,)): ok where all 4 pixels measured, inside the image,
       in front of the camera and no jump; sdf and gradient 0 elsewhere.
    """
    d_img = jnp.asarray(depth, jnp.float32)
    pose = jnp.asarray(pose, jnp.float32)
    h, w = intrinsics.height, intrinsics.width
    jump = trunc if jump is None else jump
    measured = jnp.isfinite(d_img) & (d_img >= depth_min) & (d_img <= depth_max) & (d_img > 0)
    d_img = jnp.where(measured, d_img, 0.0)

    def one(p):
        q = (p - pose[:3, 3]) @ pose[:3, :3]
        z = q[2]
        zs = jnp.where(z > 1e-6, z, 1.0)
        u = intrinsics.fx * q[0] / zs + intrinsics.cx
        v = intrinsics.fy * q[1] / zs + intrinsics.cy
        u0 = jnp.clip(jnp.floor(u), 0, w - 2)
        v0 = jnp.clip(jnp.floor(v), 0, h - 2)
        fu, fv = u - u0, v - v0
        iu, iv = u0.astype(jnp.int32), v0.astype(jnp.int32)
        corners = d_img[jnp.stack([iv, iv, iv + 1, iv + 1]), jnp.stack([iu, iu + 1, iu, iu + 1])]
        good = measured[jnp.stack([iv, iv, iv + 1, iv + 1]), jnp.stack([iu, iu + 1, iu, iu + 1])]
        inv = 1.0 / jnp.where(good, corners, 1.0)  # inverse depth is linear across a plane's image
        d = 1.0 / ((1 - fv) * ((1 - fu) * inv[0] + fu * inv[1]) + fv * ((1 - fu) * inv[2] + fu * inv[3]))
        inside = (z > 1e-6) & (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
        ok = inside & jnp.all(good) & (corners.max() - corners.min() <= jump)
        return d - z, ok

    (sdf, ok), grad = jax.vmap(jax.value_and_grad(one, has_aux=True))(jnp.asarray(points, jnp.float32))
    ok = ok & (sdf >= -trunc)
    return jnp.where(ok, jnp.minimum(sdf, trunc), 0.0), jnp.where(ok[:, None], grad, 0.0), ok


def subsample(points, mask, size: int):
    """(size, 3) points and (size,) mask: the masked points where there are at most `size`, else
    `size` of them spread over the whole set (the smallest of a fixed hash of each index, so
    the subset does not favour one end of the image)."""
    n = mask.shape[0]
    key = (jnp.arange(n, dtype=jnp.uint32) * jnp.uint32(2654435761)) >> 8  # Knuth's multiplicative hash
    key = jnp.where(mask, key.astype(jnp.float32), jnp.inf)
    if size >= n:
        return points, mask
    neg, idx = jax.lax.top_k(-key, size)
    return points[idx], jnp.isfinite(neg)


def planar_transform(params, pivot) -> jax.Array:
    """(4, 4) base_link transform: a rotation by params[2] about the vertical axis through
    `pivot`, then a shift (params[0], params[1], 0)."""
    c, s = jnp.cos(params[2]), jnp.sin(params[2])
    rot = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], jnp.float32)
    pivot = jnp.asarray(pivot, jnp.float32)
    shift = pivot - rot @ pivot + jnp.array([params[0], params[1], 0.0], jnp.float32)
    return jnp.eye(4, dtype=jnp.float32).at[:3, :3].set(rot).at[:3, 3].set(shift)


@float32_kernel
def align_to_field(points, valid, field, pivot, *, band: float, iterations: int = 8, huber: float = 0.001,
                   damping: float = 1e-3, min_points: int = 200):
    """The (dx, dy, dyaw) about `pivot` that best puts one view's points on a field's surface.

    Args:
      points: (N, 3) float32 base_link, the view's points under its current pose.
      valid: (N,) bool.
      field: (N, 3) points -> (sdf, gradient, ok), e.g. `sample_volume` or `sample_view` with
        their other arguments bound.
      pivot: (3,) the rotation's centre.
      band: points whose |sdf| is at least this (metres) do not count (the truncation's
        saturated values carry no distance).
      iterations: Gauss-Newton steps (static).
      huber: Huber threshold of the residual, metres.
      damping: Levenberg-Marquardt damping, relative to each parameter's curvature (the normal
        matrix's diagonal), with a floor of 1e-6 of its mean diagonal.
      min_points: fewer surface points: no correction (zeros, and a zero information).
    Returns:
      (params (3,), information (3, 3) (the weighted normal matrix J^T W J at the solution;
       zero with fewer than min_points), points used (), sum of squared sdf before (), after ()).
    """
    p = jnp.asarray(points, jnp.float32)
    pivot = jnp.asarray(pivot, jnp.float32)

    def residuals(params):
        moved = transform_points(p, planar_transform(params, pivot))
        sdf, grad, ok = field(moved)
        use = valid & ok & (jnp.abs(sdf) < band)
        rel = moved[:, :2] - pivot[:2]
        jac = jnp.stack([grad[:, 0], grad[:, 1], grad[:, 1] * rel[:, 0] - grad[:, 0] * rel[:, 1]], -1)
        w = jnp.where(use, jnp.minimum(1.0, huber / jnp.maximum(jnp.abs(sdf), 1e-12)), 0.0)
        return sdf, jac, w, use

    def step(params, _):
        sdf, jac, w, use = residuals(params)
        h = (jac * w[:, None]).T @ jac
        g = (jac * (w * sdf)[:, None]).sum(0)
        # Marquardt's scaling (each parameter's own curvature) plus a floor for a direction
        # the points do not constrain
        damp = damping * jnp.diag(jnp.diag(h)) + (1e-6 * jnp.trace(h) / 3.0 + 1e-12) * jnp.eye(3)
        delta = jnp.linalg.solve(h + damp, -g)
        enough = use.sum() >= min_points
        return jnp.where(enough, params + delta, params), None

    zero = jnp.zeros(3, jnp.float32)
    sdf0, _, _, use0 = residuals(zero)
    params, _ = jax.lax.scan(step, zero, None, length=iterations)
    sdf1, jac, w, use1 = residuals(params)
    n = use1.sum()
    info = jnp.where(n >= min_points, (jac * w[:, None]).T @ jac, 0.0)
    sq = lambda r, m: jnp.where(m, r**2, 0.0).sum()  # noqa: E731
    return params, info, n.astype(jnp.int32), sq(sdf0, use0), sq(sdf1, use1)


def solve_pose_graph(corrections, information, *, damping: float = 1e-6, prior=None) -> jax.Array:
    """(V, 3) zero-mean errors x of the views from pairwise corrections.

    Args:
      corrections: (V, V, 3) c[u, v]: the planar correction that put view v's points on view
        u's surface, a measurement of x_u - x_v (linearised; the diagonal is ignored).
      information: (V, V, 3, 3) each measurement's information (zero: no measurement).
      damping: Tikhonov weight relative to the mean diagonal (a view that no pair measures
        gets x = 0).
      prior: None, or (3,) the information of a zero-mean prior on each view's x (added to its
        diagonal block: a MAP estimate where the pairs measure a direction weakly).

    Returns:
      x (V, 3) minimising sum_uv (x_u - x_v - c_uv)^T H_uv (x_u - x_v - c_uv) with the sum of
      the measured views' x zero (a view no pair measures: x = 0).
    """
    c = jnp.asarray(corrections, jnp.float32)
    h = jnp.asarray(information, jnp.float32) * (1 - jnp.eye(c.shape[0]))[:, :, None, None]
    v = c.shape[0]
    sym = h + jnp.swapaxes(h, 0, 1)  # pair u-v enters both blocks
    # normal equations of the quadratic: L x = b, L the graph Laplacian with matrix weights
    lap = -sym
    lap = lap.at[jnp.arange(v), jnp.arange(v)].set(sym.sum(1))
    hc = jnp.einsum("uvij,uvj->uvi", h, c)
    b = hc.sum(1) - hc.sum(0)  # d/dx_u: +H c for pairs (u, .), -H c for pairs (., u)
    big = lap.transpose(0, 2, 1, 3).reshape(3 * v, 3 * v)
    scale = jnp.maximum(jnp.trace(big) / (3 * v), 1e-30)
    measured = (jnp.abs(sym).sum((1, 2, 3)) > 0).astype(jnp.float32)  # views some pair measures
    # sum of the measured views' x = 0 (the Laplacian's null space); the others keep x = 0
    gauge = jnp.kron(jnp.outer(measured, measured), jnp.eye(3)) * scale
    reg = damping * scale * jnp.eye(3 * v)
    if prior is not None:
        reg = reg + jnp.diag(jnp.tile(jnp.asarray(prior, jnp.float32), v))
    x = jnp.linalg.solve(big + gauge + reg, b.reshape(-1))
    return x.reshape(v, 3)


@float32_kernel
def register_views(depth, poses, intrinsics: Intrinsics, grid: Grid, *, trunc: float, rounds: int = 2,
                   max_points: int = 4096, above: float = 0.004, iterations: int = 8, huber: float = 0.001,
                   depth_min: float = 0.2, depth_max: float = 10.0,
                   min_points: int = 100,
                   prior_sigma=(0.0015, 0.0015, 0.006)) -> tuple[jax.Array, ViewAlignment]:
    """The views' poses registered to each other in x, y and yaw (module docstring).

    Args:
      depth: (V, H, W) z-depth, metres.
      poses: (V, 4, 4) optical -> base_link poses, tilt and height already right (bench-aligned).
      intrinsics: of (H, W).
      grid: the fusion's grid (static): only points inside its box take part.
      trunc: the fusion's truncation distance, metres; points count while |sdf| < trunc.
      rounds: pair-solve-and-correct rounds (static).
      max_points: each view aligns at most this many of its points above the bench (static; a
        spread subset where it has more, `subsample`).
      above: only points higher than this over the bench (z = 0) take part, metres (the bench
        fixes no x, y or yaw and would only outvote the part).
      iterations, huber: as `align_to_field`.
      depth_min, depth_max: as `sample_view`.
      min_points: a pair with fewer common surface points is no measurement.
      prior_sigma: (3,) the spread of the views' planar errors expected before registration
        (x, y metres, yaw radians; default ~ a D435 on a UR5: 1.5 mm and 0.3 deg per axis move
        a view's surface ~1.5 mm per axis, yaw ~0.35 deg), a zero-mean prior of the pose graph, with
        the residuals' sigma taken as `huber`; None: no prior.

    Returns:
      (corrected poses (V, 4, 4) float32, ViewAlignment).
    """
    depth = jnp.asarray(depth, jnp.float32)
    poses = jnp.asarray(poses, jnp.float32)
    v = depth.shape[0]
    local, seen = deproject_depth(depth, intrinsics, depth_min=depth_min, depth_max=depth_max)
    lower = jnp.asarray(grid.origin, jnp.float32)
    upper = lower + jnp.array(grid.shape, jnp.float32) * grid.voxel
    pts = transform_points(local, poses)
    keep = seen & (pts[..., 2] > above) & jnp.all((pts >= lower) & (pts <= upper), -1)
    local, keep = jax.vmap(lambda p, m: subsample(p, m, max_points))(local, keep)
    pts = transform_points(local, poses)
    n = keep.sum()
    pivot = jnp.where(n > 0, (pts * keep[..., None]).sum((0, 1)) / jnp.maximum(n, 1), (lower + upper) / 2)
    us, vs = jnp.meshgrid(jnp.arange(v), jnp.arange(v), indexing="ij")
    us, vs = us.reshape(-1), vs.reshape(-1)
    off = us != vs

    def pair(u, w, poses):
        moved = transform_points(local[w], poses[w])

        def field(p):
            return sample_view(depth[u], poses[u], intrinsics, p, trunc=trunc, depth_min=depth_min,
                               depth_max=depth_max)

        return align_to_field(moved, keep[w], field, pivot, band=trunc, iterations=iterations,
                              huber=huber, min_points=min_points)

    def rms(squares, counted):  # per view v: pooled over the pairs (., v) that counted
        total = jnp.zeros(v).at[vs].add(jnp.where(counted > 0, squares, 0.0))
        return jnp.sqrt(total / jnp.maximum(jnp.zeros(v).at[vs].add(counted.astype(jnp.float32)), 1.0))

    prior = None if prior_sigma is None else huber**2 / jnp.asarray(prior_sigma, jnp.float32) ** 2
    total = jnp.zeros((v, 3), jnp.float32)
    first = None
    for _ in range(rounds):
        params, info, used, before, after = jax.vmap(pair, in_axes=(0, 0, None))(us, vs, poses)
        info = jnp.where(off[:, None, None], info, 0.0)
        x = solve_pose_graph(params.reshape(v, v, 3), info.reshape(v, v, 3, 3), prior=prior)
        counted = jnp.where(off & (used >= min_points), used, 0)
        first = rms(before, counted) if first is None else first
        poses = jax.vmap(planar_transform, in_axes=(0, None))(-x, pivot) @ poses
        total = total - x
    return poses, ViewAlignment(total, pivot, keep.sum(-1).astype(jnp.int32), counted.reshape(v, v),
                                first, rms(after, counted))
