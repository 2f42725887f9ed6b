"""The clutter benchmark's layouts (VGN, CoRL 2020; GIGA, RSS 2021): a pile dropped into a box
and settled, or the objects packed side by side in their resting poses, plus 'drop' and 'grid'
of a given set of meshes (`benchmark_scene`). Scenes are asked for through
`sim.scene_registry` (`user_bench`)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from jaxzms.common.rotations import quat_mul
from jaxzms.sim import scene as scn
from jaxzms.sim.drops import DoesNotFit, drop_poses
from jaxzms.sim.meshes import mesh_vertices
from jaxzms.sim.rest import rest_single
from jaxzms.sim.settle_config import SettleConfig
from jaxzms.sim.worlds import LAYOUTS, settle_mujoco

BENCHMARK_LAYOUTS = ("pile", "packed")
PILE_BOX = ((0.45, 0.65), (-0.1, 0.1))
"""The box a pile is dropped into (world x, y), 20 cm square as VGN's 30 cm workspace scaled to
the 2F-85, m."""


def pile_scene(files: dict[str, Path], seed: int = 0, *, config: SettleConfig = SettleConfig(),
               region=PILE_BOX, walls=PILE_BOX, label: str = "pile") -> scn.Scene:
    """A pile as VGN / GIGA build one: every object of `files` ({label: prepared mesh}, each
    once) dropped in a seeded random orientation into a box over `region`, settled, the box
    removed, settled again (`walls` None: no box, a plain drop onto `region`). Where an object
    fits the box in none of `ORIENTATION_TRIES` turns, the box grows to hold it (`_box_for`,
    with a warning); every other pile is as before."""
    names = list(files)
    for attempt in range(config.max_attempts):
        rng = np.random.default_rng([seed, attempt])
        try:
            drop = drop_poses(names, files, rng, config, region=region)
        except DoesNotFit:  # wider than the box in every turn tried: a wider box
            if walls is None:
                raise
            region = walls = _box_for(files, region)
            drop = drop_poses(names, files, np.random.default_rng([seed, attempt]), config, region=region)
        boxed = settle_mujoco(drop, config, region=region, walls=walls)
        if not boxed.settled:
            continue
        res = settle_mujoco(boxed.objects, config, region=scn.BENCH_XY) if walls is not None else boxed
        if res.settled and res.stats.objects_on_bench == len(names):
            return scn.Scene(f"{label}{len(names)}_seed{seed}", res.objects,
                             dataclasses.replace(res.stats, attempts=attempt + 1))
    raise ValueError(f"{label} of {len(names)} objects, seed {seed}: no drop came to rest in "
                     f"{config.max_attempts} attempts")


def _box_for(files: dict[str, Path], box):
    """A square about `box`'s centre ((x0, x1), (y0, y1)) wide enough for the widest object in
    any orientation (its bounding sphere's diameter + 1 cm), with a warning: VGN's piles drop
    every object into one box, and one wider than the box in every turn could not be dropped."""
    import warnings

    (x0, x1), (y0, y1) = box
    need = 0.0
    for path in files.values():
        v = mesh_vertices(path)
        need = max(need, 2 * float(np.linalg.norm(v - (v.min(0) + v.max(0)) / 2, axis=1).max()) + 0.01)
    side = min(x1 - x0, y1 - y0)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    warnings.warn(f"the pile's {100 * side:.0f} cm box is widened to {100 * need:.1f} cm for its widest "
                  f"object (a box the objects fit in any orientation)", stacklevel=3)
    return (cx - need / 2, cx + need / 2), (cy - need / 2, cy + need / 2)


def packed_scene(files: dict[str, Path], seed: int = 0, *, gap: float = 0.01,
                 config: SettleConfig = SettleConfig()) -> scn.Scene:
    """Packed as VGN / GIGA build it: every object standing in its own resting pose (its file's
    orientation, settled) at a seeded yaw, side by side in the clutter region with `gap`
    between footprints, then settled together."""
    rng = np.random.default_rng(seed)
    (x0, x1), (y0, y1) = scn.CLUTTER_REGION
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    placed = []
    for name, path in files.items():
        obj0 = scn.PlacedObject(name, Path(path), (cx, cy), footprint=scn.footprint_radius(path))
        single = scn.Scene(name, (obj0,))
        rest = rest_single(single, pose="settle", seed=seed, config=config).objects[0]
        yaw = rng.uniform(0, 2 * math.pi)
        turn = np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])
        q = quat_mul(turn, rest.orientation)
        v = scn.PlacedObject(name, rest.mesh_file, (0.0, 0.0), z=rest.z, quat=tuple(q)).world_vertices(
            mesh_vertices(rest.mesh_file))
        mid = (v[:, :2].min(0) + v[:, :2].max(0)) / 2
        r = float(np.linalg.norm(v[:, :2] - mid, axis=1).max())
        for _ in range(2000):  # spots nearest the centre first: side by side, not scattered
            spread = 0.02 + 0.002 * _
            c = np.array([cx, cy]) + rng.uniform(-spread, spread, 2)
            if all(math.dist(c, p[1]) >= r + p[2] + gap for p in placed):
                break
        else:
            raise ValueError(f"packed layout, seed {seed}: no room for {name!r}")
        obj = scn.PlacedObject(name, rest.mesh_file, (float(c[0] - mid[0]), float(c[1] - mid[1])), yaw=yaw,
                               footprint=r, z=rest.z + 0.001, quat=tuple(float(x) for x in q))
        placed.append((obj, c, r))
    res = settle_mujoco([p[0] for p in placed], config, region=scn.BENCH_XY)
    if not res.settled:
        raise ValueError(f"packed layout of {len(placed)} objects, seed {seed}: did not come to rest")
    return scn.Scene(f"packed{len(placed)}_seed{seed}", res.objects, res.stats)


def benchmark_scene(layout: str, files: dict[str, Path], seed: int = 0, *,
                    config: SettleConfig = SettleConfig()) -> scn.Scene:
    """A clearing world of the given objects: 'pile' or 'packed' (`BENCHMARK_LAYOUTS`), 'drop'
    (dropped onto the clutter region and settled) or 'grid' (their file's pose, apart)."""
    if layout == "pile":
        return pile_scene(files, seed, config=config)
    if layout == "packed":
        return packed_scene(files, seed, config=config)
    if layout == "drop":
        return pile_scene(files, seed, config=config, region=scn.CLUTTER_REGION, walls=None, label="drop")
    if layout == "grid":
        rng = np.random.default_rng(seed)
        (x0, x1), (y0, y1) = scn.CLUTTER_REGION
        placed = []
        for name, path in files.items():
            r = scn.footprint_radius(path)
            for _ in range(10000):
                xy = (float(rng.uniform(x0 + r, x1 - r)), float(rng.uniform(y0 + r, y1 - r)))
                if all(math.dist(xy, p.xy) > r + p.footprint + 0.005 for p in placed):
                    break
            placed.append(scn.PlacedObject(name, Path(path), xy, float(rng.uniform(0, 2 * math.pi)), r))
        return scn.Scene(f"grid{len(files)}_seed{seed}", tuple(placed))
    raise ValueError(f"layout must be one of {BENCHMARK_LAYOUTS + LAYOUTS}, got {layout!r}")


__all__ = ["BENCHMARK_LAYOUTS", "PILE_BOX", "benchmark_scene", "packed_scene", "pile_scene"]
