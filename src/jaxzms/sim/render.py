"""Camera poses and z-depth images of the workcell, by C MuJoCo rays or by MJX rays.

Depth is z-depth along the optical axis in metres; pixels whose ray hits nothing (or only
geoms beyond `cutoff`) are 0, which `deproject_depth` treats as invalid.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxzms.kernels.camera import Intrinsics
from jaxzms.sim import scene as scn

OPTICAL_SITE = "camera_depth_optical_frame"


def unit_rays(intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """(H*W, 3) unit ray directions in the optical frame and their z components (cos of angle)."""
    u, v = np.meshgrid(np.arange(intrinsics.width), np.arange(intrinsics.height))
    rays = np.stack(
        [(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, np.ones(u.shape)], -1
    )
    rays = rays.reshape(-1, 3)
    norm = np.linalg.norm(rays, axis=1)
    return rays / norm[:, None], 1.0 / norm


def camera_poses(model, qpos: np.ndarray) -> np.ndarray:
    """(V, 4, 4) float64 camera_depth_optical_frame -> base_link transforms, by C MuJoCo."""
    import mujoco

    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, OPTICAL_SITE)
    poses = np.tile(np.eye(4), (len(qpos), 1, 1))
    for k, q in enumerate(np.asarray(qpos, float)):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        poses[k, :3, :3] = data.site_xmat[site].reshape(3, 3)
        poses[k, :3, 3] = data.site_xpos[site] - scn.BASE_IN_WORLD
    return poses


def depth_mujoco(
    model,
    qpos: np.ndarray,
    intrinsics: Intrinsics,
    *,
    cutoff: float = 20.0,
    with_geom: bool = False,
    with_incidence: bool = False,
):
    """(V, H, W) float32 z-depth by C MuJoCo's `mj_multiRay` (BVH-accelerated, CPU).

    Args:
      model: MjModel of the scene.
      qpos: (V, 6) joint angles, one row per view.
      intrinsics: camera intrinsics.
      cutoff: ignore geoms further than this along the ray, metres.
      with_geom: also return (V, H, W) int32 ids of the geoms hit (-1: none).
      with_incidence: also return (V, H, W) float32 |cos| of the angle between each ray and the
        surface normal it hits (0 where nothing is hit).
    """
    import mujoco

    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, OPTICAL_SITE)
    rays, cos = unit_rays(intrinsics)
    n = len(rays)
    groups = np.array(scn.SCENE_GROUPS, np.uint8)
    depth = np.zeros((len(qpos), intrinsics.height, intrinsics.width), np.float32)
    geoms = np.full(depth.shape, -1, np.int32)
    geomid = np.zeros(n, np.int32)
    dist = np.zeros(n, np.float64)
    normal = np.zeros(3 * n, np.float64)
    incidence = np.zeros(depth.shape, np.float32)
    for k, q in enumerate(np.asarray(qpos, float)):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        rot = data.site_xmat[site].reshape(3, 3)
        vec = np.ascontiguousarray((rays @ rot.T).reshape(-1))
        mujoco.mj_multiRay(
            model,
            data,
            data.site_xpos[site].copy(),
            vec,
            groups,
            1,
            -1,
            geomid,
            dist,
            normal if with_incidence else None,
            n,
            cutoff,
        )
        hit = geomid >= 0
        depth[k] = np.where(hit, dist * cos, 0.0).reshape(depth.shape[1:])
        geoms[k] = geomid.reshape(depth.shape[1:])
        if with_incidence:
            c = np.abs(np.sum(normal.reshape(-1, 3) * vec.reshape(-1, 3), axis=1))
            incidence[k] = np.where(hit, c, 0.0).reshape(depth.shape[1:])
    extra = ((geoms,) if with_geom else ()) + ((incidence,) if with_incidence else ())
    return (depth, *extra) if extra else depth


def mjx_depth_fn(model, intrinsics: Intrinsics):
    """A pure JAX function qpos (6,) -> (H, W) z-depth by `mjx.ray`; jit and vmap it yourself.

    mjx.ray tests every triangle of every mesh for every ray (no BVH): exact, simple and
    batched, but slow for big images on CPU. Geoms outside SCENE_GROUPS are skipped.
    """
    import jax
    import jax.numpy as jnp
    import mujoco

    mjx = quiet_mjx()
    mx = mjx.put_model(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, OPTICAL_SITE)
    rays, cos = unit_rays(intrinsics)
    rays, cos = jnp.asarray(rays, jnp.float32), jnp.asarray(cos, jnp.float32)
    groups = tuple(int(g) for g in scn.SCENE_GROUPS)

    def depth(qpos):
        d = mjx.make_data(mx).replace(qpos=qpos)
        d = mjx.kinematics(mx, d)
        pnt = d.site_xpos[site]
        vecs = rays @ d.site_xmat[site].T
        dist, geom = jax.vmap(lambda v: mjx.ray(mx, d, pnt, v, groups))(vecs)
        z = jnp.where(geom >= 0, dist * cos, 0.0)
        return z.reshape(intrinsics.height, intrinsics.width)

    return depth


def quiet_mjx():
    """`mujoco.mjx`, imported without the "Failed to import warp" lines it prints where the
    optional warp-lang is absent (an optional backend is quiet unless asked for)."""
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        from mujoco import mjx
    return mjx


def warp_available() -> bool:
    """Whether the MJX Warp batch renderer can be used (warp-lang installed); quiet either way."""
    import importlib.util

    if importlib.util.find_spec("warp") is None:
        return False
    try:
        quiet_mjx()
        import mujoco.mjx.warp as mjxw

        return bool(mjxw.WARP_INSTALLED)
    except ImportError:
        return False


def depth_warp(
    model, qpos: np.ndarray, intrinsics: Intrinsics, *, kernel_cache: str | None = None
) -> np.ndarray:
    """(N, H, W) float32 z-depth of N joint poses in one call of the MJX Warp batch renderer.

    Each pose is one Warp world (BVH per world, GPU or CPU). The model's camera gets the
    intrinsics' vertical field of view; the renderer's pinhole is centred with square pixels,
    so other intrinsics raise ValueError.
    """
    qpos = np.asarray(qpos, np.float32).reshape(-1, model.nq)
    fn = warp_depth_fn(model, intrinsics, len(qpos), kernel_cache=kernel_cache)
    return np.asarray(fn(qpos), np.float32)


def warp_depth_fn(model, intrinsics: Intrinsics, nworld: int, *, kernel_cache: str | None = None):
    """A function qpos (nworld, nq) -> (nworld, H, W) z-depth (a JAX array, on the device) by
    the MJX Warp batch renderer, its model and render context built once for many calls.

    Raises:
      ValueError: intrinsics the renderer cannot take (off-centre principal point, or
        non-square pixels).
    """
    import math
    import tempfile

    import jax
    import jax.numpy as jnp
    import mujoco

    mjx = quiet_mjx()
    from mujoco.mjx.warp import warp as wp

    k = intrinsics
    centred = abs(k.cx - (k.width - 1) / 2) < 1e-6 and abs(k.cy - (k.height - 1) / 2) < 1e-6
    if not centred or abs(k.fx - k.fy) > 1e-6 * k.fx:
        raise ValueError(f"the Warp renderer needs a centred principal point and square pixels, got {k}")
    wp.config.kernel_cache_dir = kernel_cache or str(Path(tempfile.gettempdir()) / "jaxzms_warp_cache")
    model = copy_model(model)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "d435_depth")
    model.cam_fovy[cam] = math.degrees(2 * math.atan(k.height / 2 / k.fy))
    mx = mjx.put_model(model, impl="warp")
    groups = [g for g, on in enumerate(scn.SCENE_GROUPS) if on]
    ctx = mjx.create_render_context(
        mjm=model,
        nworld=nworld,
        cam_res=(k.width, k.height),
        render_rgb=False,
        render_depth=True,
        enabled_geom_groups=groups,
    )
    forward = jax.jit(jax.vmap(mjx.forward, in_axes=(None, 0)))
    refit, draw = jax.jit(mjx.refit_bvh), jax.jit(mjx.render)

    def depth(qpos):
        qpos = jnp.asarray(qpos, jnp.float32).reshape(nworld, model.nq)
        data = jax.vmap(lambda q: mjx.make_data(model, impl="warp").replace(qpos=q))(qpos)
        data = refit(mx, forward(mx, data), ctx.pytree())
        _, d, _ = draw(mx, data, ctx.pytree())
        return d.reshape(nworld, -1)[:, : k.width * k.height].reshape(nworld, k.height, k.width)

    return depth


def copy_model(model):
    """A copy of an MjModel (so a camera can be changed without touching the caller's)."""
    import copy

    return copy.deepcopy(model)


__all__ = [
    "OPTICAL_SITE", "camera_poses", "copy_model", "depth_mujoco", "depth_warp", "mjx_depth_fn",
    "quiet_mjx", "unit_rays", "warp_available", "warp_depth_fn"
]
