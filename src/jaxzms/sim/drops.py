"""Drop poses: which library objects a seeded world holds, and the seeded orientations and
heights they are dropped from (onto the objects below where they overlap)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from jaxzms.common.rotations import quat_to_matrix, random_quat
from jaxzms.sim import meshes
from jaxzms.sim import scene as scn
from jaxzms.sim.meshes import mesh_vertices
from jaxzms.sim.settle_config import SettleConfig

# --------------------------------------------------------------------------------------------
# Drop poses


def library_files(names=None) -> dict[str, Path]:
    """{name: mesh file} of library objects (default: the clutter's, all but two_cubes)."""
    names = list(names) if names else [k for k in meshes.OBJECTS if k != "two_cubes"]
    unknown = sorted(set(names) - set(meshes.OBJECTS))
    if unknown:
        raise ValueError(f"unknown object(s) {unknown}; choose from {sorted(meshes.OBJECTS)}")
    folder = scn.object_dir()
    return {k: folder / f"{k}.obj" for k in names}


def composition(n: int, seed: int, names: list[str]) -> list[str]:
    """The n object names of world `seed` (drawn once; resampled drops keep them)."""
    if n < 0 or not names:
        raise ValueError(f"need n >= 0 objects from a non-empty list, got n={n}, names={names}")
    rng = np.random.default_rng([seed, 0x6A7A])
    return [names[i] for i in rng.integers(len(names), size=n)]


class DoesNotFit(ValueError):
    """An object whose bounding circle is wider than the drop region in every turn tried."""


ORIENTATION_TRIES = 100
"""Random orientations `drop_poses` draws for an object before it gives up on fitting it into the
region (a 14 cm part fits a pile's 20 cm box in ~80 % of them; the draws after the first change
nothing for an object that fits at once, so layouts that always fitted are as they were)."""


def drop_poses(names: list[str], files: dict[str, Path], rng: np.random.Generator,
               config: SettleConfig = SettleConfig(), *,
               region=scn.CLUTTER_REGION) -> tuple[scn.PlacedObject, ...]:
    """Start poses of a drop: each object turned at random (again, where its bounding circle is
    wider than the region), its bounding circle inside the clutter region, at a spot clear of
    the objects before it if one is found in `placement_tries`, its lowest point `drop_gap` above
    the bench or the objects under it."""
    (x0, x1), (y0, y1) = region
    placed, columns = [], []  # columns: (x, y, radius, top z) of the objects so far
    for name in names:
        for _ in range(ORIENTATION_TRIES):  # an object wider than the region in this turn: turn again
            q = random_quat(rng)
            v = mesh_vertices(files[name]) @ quat_to_matrix(q).T
            lo, hi = v.min(0), v.max(0)
            mid = (lo[:2] + hi[:2]) / 2
            r = float(np.linalg.norm(v[:, :2] - mid, axis=1).max())
            if 2 * r < min(x1 - x0, y1 - y0):
                break
        else:
            raise DoesNotFit(f"object {name!r} ({2 * r:.3f} m across) does not fit the clutter region "
                             f"in {ORIENTATION_TRIES} random orientations")
        for _ in range(config.placement_tries):
            c = rng.uniform([x0 + r, y0 + r], [x1 - r, y1 - r])
            under = [col for col in columns if math.dist(c, col[:2]) < r + col[2]]
            if not under:
                break
        bottom = max([scn.BENCH_TOP_Z] + [col[3] for col in under]) + config.drop_gap
        columns.append((c[0], c[1], r, bottom + hi[2] - lo[2]))
        rot = quat_to_matrix(q)
        placed.append(scn.PlacedObject(
            name, files[name], (float(c[0] - mid[0]), float(c[1] - mid[1])),
            yaw=math.atan2(rot[1, 0], rot[0, 0]), footprint=float(np.linalg.norm(v[:, :2], axis=1).max()),
            z=float(bottom - lo[2] - scn.BENCH_TOP_Z), quat=tuple(float(x) for x in q)))
    return tuple(placed)


def settled_object(obj: scn.PlacedObject, qpos7) -> scn.PlacedObject:
    """`obj` moved to a free joint's (position, quaternion w x y z), world frame."""
    p, q = np.asarray(qpos7[:3], float), np.asarray(qpos7[3:7], float)
    q = q / np.linalg.norm(q)
    rot = quat_to_matrix(q)
    return dataclasses.replace(obj, xy=(float(p[0]), float(p[1])), z=float(p[2] - scn.BENCH_TOP_Z),
                               yaw=math.atan2(rot[1, 0], rot[0, 0]), quat=tuple(float(x) for x in q))


__all__ = ["DoesNotFit", "ORIENTATION_TRIES", "composition", "drop_poses", "library_files", "settled_object"]
