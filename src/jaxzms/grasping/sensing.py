"""The sensed scene a grasp type reads: the cloud voxelised at the type's leaf, its ZMS at rho
and its PCA normals, exact (capacities chosen and grown here, outside jit)."""

from __future__ import annotations

import functools

import jax
import numpy as np

from jaxzms import host
from jaxzms.capacity import Capacities, RunOutcome, cell_capacity_for, run_growing
from jaxzms.grasping.config import GraspConfig
from jaxzms.grasping.protocol import SensedScene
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
    if config.leaf is not None:
        pts = host.voxel(pts, config.leaf)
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
