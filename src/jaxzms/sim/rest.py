"""Objects at rest on their own: one object (a library mesh or the user's) dropped, or settled
from its file's orientation, until it lies still on the bench, before a scan."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from jaxzms.common.rotations import quat_to_matrix, random_quat
from jaxzms.sim import scene as scn
from jaxzms.sim.meshes import mesh_vertices
from jaxzms.sim.settle_config import SettleConfig
from jaxzms.sim.worlds import settle_mujoco

# --------------------------------------------------------------------------------------------
# Objects at rest on their own


POSES = ("drop", "settle", "as-is")
"""How a single object meets the bench before it is scanned: 'drop' (turned by a seeded random
rotation, dropped and settled), 'settle' (the file's orientation, dropped and settled: a part
standing on a thin edge tips over first), 'as-is' (placed in the file's orientation, no physics)."""

SINGLE_REGION_HALF = 0.3
"""A single object's drop fails if its centre of mass leaves this far from its start, m."""


def start_pose(obj: scn.PlacedObject, quat, config: SettleConfig) -> scn.PlacedObject:
    """`obj` turned to `quat` (w, x, y, z, world), its bounding box centred over its own xy
    and its lowest point `drop_gap` above the bench."""
    q = np.asarray(quat, float) / np.linalg.norm(quat)
    rot = quat_to_matrix(q)
    v = mesh_vertices(obj.mesh_file) @ rot.T
    lo, hi = v.min(0), v.max(0)
    mid = (lo[:2] + hi[:2]) / 2
    return dataclasses.replace(
        obj, xy=(float(obj.xy[0] - mid[0]), float(obj.xy[1] - mid[1])), yaw=math.atan2(rot[1, 0], rot[0, 0]),
        z=float(config.drop_gap - lo[2]), quat=tuple(float(x) for x in q),
        footprint=float(np.linalg.norm(v[:, :2] - mid, axis=1).max()))


def recentred(obj: scn.PlacedObject, xy) -> scn.PlacedObject:
    """`obj` slid over the bench so that its bounding box's centre lies over `xy` (world): a
    horizontal move keeps a resting object at rest, and the scan poses look at `xy`."""
    v = obj.world_vertices(mesh_vertices(obj.mesh_file))
    mid = (v[:, :2].min(0) + v[:, :2].max(0)) / 2
    return dataclasses.replace(obj, xy=(float(obj.xy[0] + xy[0] - mid[0]), float(obj.xy[1] + xy[1] - mid[1])))


def rest_single(scene: scn.Scene, *, pose: str = "drop", seed: int = 0,
                config: SettleConfig = SettleConfig()) -> scn.Scene:
    """A one-object scene with its object at rest on the bench, where the scan looks.

    Args:
      scene: one object (its xy: where it should rest; its orientation: the file's, for 'settle').
      pose: one of `POSES`.
      seed: the drop orientation's seed ('drop'; attempt k of a drop that does not settle
        draws from (seed, k)).
      config: the settling (the trials' physics, so the rest pose is one in the trials too).

    Returns:
      the scene with the resting pose and its `settle` stats ('as-is': unchanged).

    Raises:
      ValueError: a scene of several objects, an unknown pose, or no attempt came to rest.
    """
    if pose not in POSES:
        raise ValueError(f"pose must be one of {POSES}, got {pose!r}")
    if pose == "as-is":
        return scene
    if len(scene.objects) != 1:
        raise ValueError(f"rest_single takes a one-object scene, {scene.name!r} has {len(scene.objects)}")
    obj = scene.objects[0]
    h = SINGLE_REGION_HALF
    region = ((obj.xy[0] - h, obj.xy[0] + h), (obj.xy[1] - h, obj.xy[1] + h))
    for attempt in range(config.max_attempts):
        rng = np.random.default_rng([seed, attempt])
        quat = random_quat(rng) if pose == "drop" else obj.orientation
        res = settle_mujoco([start_pose(obj, quat, config)], config, region=region)
        if res.settled:
            stats = dataclasses.replace(res.stats, attempts=attempt + 1)
            return scn.Scene(scene.name, (recentred(res.objects[0], obj.xy),), stats)
    raise ValueError(f"{obj.name}: no drop came to rest in {config.max_attempts} attempts of "
                     f"{config.max_time:g} s (pose {pose!r}; try --pose as-is)")


def resting_object(name: str | None = None, *, mesh_file=None, scale: float = 1.0, pose: str = "auto",
                   seed: int = 0, config: SettleConfig = SettleConfig()) -> scn.Scene:
    """One object at the thesis's place, at rest: a library object by `name`, or a user mesh.

    Args:
      name: a library object (ignored with `mesh_file`).
      mesh_file: a user mesh (OBJ / STL / PLY, metres after `scale`; `scene.user_object`).
      pose: one of `POSES`, or 'auto': 'drop' for a user mesh (its file's orientation means
        nothing), 'as-is' for a library object (authored in a resting pose, upright).
      seed: the drop's seed.
    """
    if pose == "auto":
        pose = "drop" if mesh_file is not None else "as-is"
    if mesh_file is not None:
        path = Path(mesh_file)
        scene = scn.single(path.stem, mesh_file=scn.user_object(path, scale=scale))
    else:
        scene = scn.single(name)
    return rest_single(scene, pose=pose, seed=seed, config=config)


__all__ = ["POSES", "SINGLE_REGION_HALF", "recentred", "rest_single", "resting_object", "start_pose"]
