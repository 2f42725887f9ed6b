"""The sensed scene a grasp type reads: the cloud voxelised at the type's leaf, its ZMS at rho
and its PCA normals, exact (capacities chosen and grown here, outside jit)."""

from __future__ import annotations

import functools

import jax
import numpy as np

from jaxzms.cloud import drivers
from jaxzms.cloud.capacity import Capacities, RunOutcome, cell_capacity_for, run_growing
from jaxzms.common.compile import next_pow2
from jaxzms.common.units import warn_implausible
from jaxzms.grasping.config import GraspConfig
from jaxzms.grasping.protocol import SensedScene
from jaxzms.kernels import occupancy
from jaxzms.kernels.normals import ball_features, estimate_normals
from jaxzms.kernels.overflow import reduce_flags
from jaxzms.kernels.zms import zero_moment_shift


@functools.cache
def _jitted_features(batched: bool, same_ball: bool):
    def one(points, valid, radius, normal_radius, cell_capacity):
        if same_ball:  # one walk of the cell grid gives both
            return ball_features(points, radius, valid=valid, cell_capacity=cell_capacity)
        z = zero_moment_shift(points, radius, valid=valid, cell_capacity=cell_capacity)
        return z, estimate_normals(points, normal_radius, valid=valid, cell_capacity=cell_capacity)

    def run(points, valid, radius, normal_radius, *, cell_capacity: int):
        if batched:
            return jax.vmap(lambda p, v: one(p, v, radius, normal_radius, cell_capacity))(points, valid)
        return one(points, valid, radius, normal_radius, cell_capacity)

    return jax.jit(run, static_argnames="cell_capacity")


def prepare_cloud(points, config: GraspConfig) -> np.ndarray:
    """The cloud a grasp type ranks: finite rows, voxelised at `config.voxel_size` if set."""
    pts = np.asarray(points, np.float32)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        raise ValueError("the cloud has no finite points to grasp")
    warn_implausible(pts, radius=config.radius, voxel_size=config.leaf, bench_z=config.bench_z, stacklevel=4)
    if config.leaf is not None:
        pts = drivers.voxel(pts, config.leaf, check_units=False)
    return pts


def features(clouds: np.ndarray, valid: np.ndarray, config: GraspConfig, batched: bool):
    """ZMS shift and normals, exact: the cell capacity is allocated from the fullest grid cell of
    every scene at both radii (`cell_capacity_for`), and grown if a run still cuts one."""
    radii = sorted({config.radius, config.normal_ball})
    fn = _jitted_features(batched, len(radii) == 1)

    def attempt(caps: Capacities) -> RunOutcome:
        z, nr = fn(clouds, valid, np.float32(config.radius), np.float32(config.normal_ball),
                   cell_capacity=caps.cell_capacity)
        flags = int(reduce_flags(z.flags) | reduce_flags(nr.flags))
        return RunOutcome((z.shift, nr.normal), flags, {})

    first = Capacities(cell_capacity=cell_capacity_for(clouds, radii, valid=valid))
    out, _ = run_growing(attempt, first, what="LoCoMo features")
    return jax.device_get(out)


def sense(points, config: GraspConfig) -> SensedScene:
    """One cloud's `SensedScene` at the config's leaf, rho and normal radius."""
    cloud = prepare_cloud(points, config)
    valid = np.ones(len(cloud), bool)
    shift, normal = features(cloud, valid, config, batched=False)
    return SensedScene(cloud, valid, np.asarray(shift), np.asarray(normal))


UNKNOWN_VOXEL = 0.004
"""Voxel edge of the free / unknown space map of `unknown_space`, m (coarser where the scene
would need more than `SPACE_VOXELS`)."""
SPACE_VOXELS = 300_000
"""Most voxels `unknown_space` maps before it coarsens its grid."""


@functools.cache
def _jitted_space(grid_shape: tuple, intrinsics, depth_min: float, depth_max: float):
    def run(points, valid, depth, poses, origin, voxel):
        grid = occupancy.Grid(origin, voxel, grid_shape)
        return occupancy.space_map(points, valid, depth, poses, intrinsics, grid, depth_min=depth_min,
                                   depth_max=depth_max, band=UNKNOWN_VOXEL)

    return jax.jit(run)


def unknown_space(cloud, depth, poses, intrinsics, config: GraspConfig = GraspConfig(), *,
                  depth_min: float = 0.2, depth_max: float = 10.0,
                  voxel: float = UNKNOWN_VOXEL) -> np.ndarray:
    """(K, 3) centres of the voxels near `cloud` that no view saw free and no cloud point
    occupies: what a grasp must not sweep through (`rank_grasps(..., obstacles=)`). A cloud
    in millimetres is refused (the grid would be enormous).

    The grid covers the cloud's bounding box grown by the gripper's open reach in x and y, from
    the bench top to the palm's height above the cloud (`kernels.occupancy`).

    Args:
      cloud: (N, 3) the sensed cloud, base_link; depth: (V, H, W) the views' z-depth, m;
        poses: (V, 4, 4) optical -> base_link; intrinsics: the views' `Intrinsics`.
    """
    g = config.gripper
    reach = g.stroke / 2 + g.finger_thickness + config.open_margin
    height = g.pad_height + g.finger_length + g.palm_size[2]
    cloud = np.asarray(cloud, np.float32)
    if len(cloud) and np.all(np.isfinite(cloud)):  # a wide scene (clutter) gets coarser voxels
        span = np.ptp(cloud, axis=0) + [2 * reach, 2 * reach, height]
        voxel = max(voxel, float(np.cbrt(np.prod(span) / SPACE_VOXELS)) * 1.05)
        if voxel > 0.02:
            raise ValueError(f"the cloud spans {np.ptp(cloud, axis=0).max():.3g} m: too wide for a "
                             "tabletop's unknown-space map (is it in millimetres?)")
    grid = occupancy.grid_around(cloud, voxel=voxel, margin_xy=reach, height=height, bench_z=config.bench_z,
                                 max_voxels=2 * SPACE_VOXELS)
    n = next_pow2(len(cloud))
    pts = np.zeros((n, 3), np.float32)
    pts[: len(cloud)] = cloud
    fn = _jitted_space(grid.shape, intrinsics, float(depth_min), float(depth_max))
    sm = fn(pts, np.arange(n) < len(cloud), np.asarray(depth, np.float32), np.asarray(poses, np.float32),
            grid.origin, np.float32(grid.voxel))
    return np.asarray(sm.centre)[np.asarray(sm.unknown)]


def views_see(points, depth, poses, intrinsics, *, depth_min: float = 0.2,
              depth_max: float = 10.0) -> np.ndarray:
    """(M,) int: how many views see each base_link point's place: it lies in front of the view,
    between the near and far limits, and projects onto a pixel that returned depth (a view's
    invalid pixels, its D435 left band, shadows and dropouts, see nothing there). Occlusion by
    other surfaces is not tested (the place may be empty now: a push's predicted overhang).

    Args:
      points: (M, 3) base_link; depth: (V, H, W) z-depth, metres (0 invalid); poses: (V, 4, 4)
        optical -> base_link; intrinsics: the views' `Intrinsics`.
    """
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    depth = np.asarray(depth)
    count = np.zeros(len(pts), int)
    k = intrinsics
    for d, pose in zip(depth, np.asarray(poses, np.float64)):
        cam = (pts - pose[:3, 3]) @ pose[:3, :3]  # base_link -> optical
        z = cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.floor(k.fx * cam[:, 0] / z + k.cx + 0.5)
            v = np.floor(k.fy * cam[:, 1] / z + k.cy + 0.5)
        inside = ((z >= depth_min) & (z <= depth_max) & (u >= 0) & (u < d.shape[1])
                  & (v >= 0) & (v < d.shape[0]))
        hit = np.zeros(len(pts), bool)
        hit[inside] = d[v[inside].astype(int), u[inside].astype(int)] > 0
        count += hit
    return count


__all__ = [
    "SPACE_VOXELS", "UNKNOWN_VOXEL", "features", "prepare_cloud", "sense", "unknown_space", "views_see"
]
