"""Settled clutter in C MuJoCo: a world's objects dropped and simulated until at rest.

A world's objects (drawn once from its seed, `drops.composition`) are dropped in seeded random
orientations a few centimetres above the clutter region (`drops.drop_poses`: onto the objects
below where they overlap) and simulated until at rest, in the grasp trials' physics
(`trial_world.objects_spec`: the same convex parts, masses and friction) with stiffer contacts
and damping (`settle_config.SettleConfig`). A drop that is not at rest within `max_time`, or
loses an object off the region, is resampled from (seed, attempt): a seed gives the same world
every time. C MuJoCo settles on the CPU (one world per thread, `drop_clutters`); many worlds in
one jitted MJX call: `settle_mjx`; one object on its own: `rest`. A batch of worlds shares one
rendering model: `pool`.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from jaxzms.sim import scene as scn
from jaxzms.sim.drops import composition, drop_poses, library_files, settled_object
from jaxzms.sim.meshes import mesh_vertices
from jaxzms.sim.settle_config import SettleConfig
from jaxzms.sim.trial_world import objects_spec

BENCH_CENTRE, BENCH_HALF = scn.BENCH_CENTRE, scn.BENCH_HALF
"""The bench box (`scene`'s); a pool parks unused copies inside it."""

LAYOUTS = ("drop", "grid")
"""Clutter layouts: 'drop' (settled, `drop_clutter`), 'grid' (upright, apart: `scene.clutter`)."""


# --------------------------------------------------------------------------------------------
# Settling in C MuJoCo


def apply_damping(model: mujoco.MjModel, rate: float) -> None:
    """Set every free joint's damping to `rate` x its body's mass (linear dofs) and mean
    principal inertia (angular dofs), in place."""
    for j in np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE):
        b, adr = model.jnt_bodyid[j], model.jnt_dofadr[j]
        model.dof_damping[adr: adr + 3] = rate * model.body_mass[b]
        model.dof_damping[adr + 3: adr + 6] = rate * model.body_inertia[b].mean()


def settle_model(objects, config: SettleConfig = SettleConfig(), *, walls=None) -> mujoco.MjModel:
    """The settling world of `objects` (at their start poses): the trials' physics and free
    objects (bodies 1..n, qpos and qvel in object order) with `config`'s damping and no-slip
    passes, and the bench as the plane of its top. (On the box, MJX's float32 box-mesh
    contacts kept a resting cube chattering at 1-3 cm/s; on the plane it rests below 1 mm/s,
    and the region check ends a drop long before anything reaches the bench's edges.)"""
    spec, _ = objects_spec(scn.Scene("settle", tuple(objects)), config.trial)
    spec.modelname = "settle"
    spec.option.noslip_iterations = config.noslip_iterations
    bench = spec.geom("bench")
    bench.type = mujoco.mjtGeom.mjGEOM_PLANE
    bench.pos = [BENCH_CENTRE[0], BENCH_CENTRE[1], scn.BENCH_TOP_Z]
    bench.size = [BENCH_HALF[0], BENCH_HALF[1], 0.01]
    if walls is not None:  # a box round ((x0, x1), (y0, y1)) for the objects to pile in
        (x0, x1), (y0, y1) = walls
        t, h = 0.01, 0.3
        for k, (cx, cy, hx, hy) in enumerate((((x0 + x1) / 2, y0 - t, (x1 - x0) / 2 + 2 * t, t),
                                              ((x0 + x1) / 2, y1 + t, (x1 - x0) / 2 + 2 * t, t),
                                              (x0 - t, (y0 + y1) / 2, t, (y1 - y0) / 2),
                                              (x1 + t, (y0 + y1) / 2, t, (y1 - y0) / 2))):
            spec.worldbody.add_geom(name=f"wall_{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, h],
                                    pos=[cx, cy, scn.BENCH_TOP_Z + h], contype=bench.contype,
                                    conaffinity=bench.conaffinity, friction=bench.friction)
    model = spec.compile()
    apply_damping(model, config.damping)
    return model


def reach(objects) -> np.ndarray:
    """(n,) each object's farthest mesh vertex from its origin, m (for speed bounds)."""
    return np.array([np.linalg.norm(mesh_vertices(o.mesh_file), axis=1).max() for o in objects])


def object_speeds(qvel, radius) -> np.ndarray:
    """(..., n) bound on the speed of any point of each free body, |v| + |w| r, m/s.

    Args:
      qvel: (..., n * 6) free-joint velocities (linear velocity of the origin, world; angular
        velocity, local); radius: (n,) farthest point from each origin, m.
    """
    v = np.asarray(qvel, float).reshape(*np.shape(qvel)[:-1], -1, 6)
    return np.linalg.norm(v[..., :3], axis=-1) + np.linalg.norm(v[..., 3:], axis=-1) * radius


def inside(com, rect, margin: float = 0.0) -> np.ndarray:
    """(n,) whether each centre of mass (n, 3), world, is over `rect` ((x0, x1), (y0, y1))
    grown by `margin` and above the bench top."""
    (x0, x1), (y0, y1) = rect
    c = np.asarray(com, float)
    return ((c[:, 0] >= x0 - margin) & (c[:, 0] <= x1 + margin) & (c[:, 1] >= y0 - margin)
            & (c[:, 1] <= y1 + margin) & (c[:, 2] > scn.BENCH_TOP_Z))


def penetration(model: mujoco.MjModel, qpos) -> float:
    """Deepest interpenetration (m, >= 0) of any two collision geoms at `qpos` (C collision)."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    return float(max(0.0, -data.contact.dist[: data.ncon].min())) if data.ncon else 0.0


class Settled(NamedTuple):
    """One drop's outcome.

    Attributes:
      objects: the objects at their final poses; settled: at rest in time, none lost;
      stats: measured at the end (attempts = 1; the caller counts its resamples).
    """

    objects: tuple
    settled: bool
    stats: scn.SettleStats


def rest_index(speeds, times, config: SettleConfig) -> int | None:
    """Index of the first check that ends a rest window: it and the `rest_checks` - 1 checks
    before it below rest_speed, the window starting at or after min_time; or None.

    Args:
      speeds: (C,) the fastest object speed over the steps since the check before, m/s.
      times: (C,) simulated time of each check, s.
    """
    k = config.rest_checks
    dt = config.steps_per_check * config.trial.timestep
    calm = np.asarray(speeds) < config.rest_speed
    for i in range(k - 1, len(calm)):
        if calm[i - k + 1: i + 1].all() and times[i - k + 1] - dt >= config.min_time - 1e-9:
            return i
    return None


def window_speed(speeds, index: int, config: SettleConfig) -> float:
    """Fastest object speed over the rest window that ends at check `index`, m/s."""
    return float(np.max(speeds[max(0, index - config.rest_checks + 1): index + 1]))


def settle_mujoco(objects, config: SettleConfig = SettleConfig(), *, region=scn.CLUTTER_REGION,
                  walls=None) -> Settled:
    """Drop `objects` from their poses and simulate (C MuJoCo) until at rest, an object leaves
    `region` ((x0, x1), (y0, y1), world, grown by `config.region_margin`; default the clutter
    region), or `max_time`; `walls`: a box round that rectangle holds them (a pile's)."""
    model = settle_model(objects, config, walls=walls)
    data = mujoco.MjData(model)
    radius = reach(objects)
    speeds, times, lost = [], [], False
    for _ in range(config.checks):
        top = 0.0
        for _ in range(config.steps_per_check):
            mujoco.mj_step(model, data)
            top = max(top, float(object_speeds(data.qvel, radius).max(initial=0.0)))
        speeds.append(top)
        times.append(data.time)
        if not inside(data.xipos[1:], region, config.region_margin).all():
            lost = True
            break
        if rest_index(speeds, times, config) is not None:
            break
    rest = None if lost else rest_index(speeds, times, config)
    speed = speeds[-1] if rest is None else window_speed(speeds, rest, config)
    return outcome(model, objects, data.qpos.copy(), data.xipos[1:].copy(), speed, data.time,
                   rest is not None, "mujoco")


def outcome(model, objects, qpos, com, speed: float, time_s: float, settled: bool, backend: str) -> Settled:
    """A drop's `Settled` from its final state (penetration by C collision on `model`)."""
    final = tuple(settled_object(o, qpos[7 * k: 7 * k + 7]) for k, o in enumerate(objects))
    stats = scn.SettleStats(max_penetration_m=penetration(model, qpos), max_speed_m_s=float(speed),
                            objects_on_bench=int(inside(com, scn.BENCH_XY).sum()), time_s=float(time_s),
                            attempts=1, backend=backend)
    return Settled(final, settled, stats)


def drop_name(n: int, seed: int) -> str:
    return f"clutter{n}_drop_seed{seed}"


def drop_clutter(n: int = 15, seed: int = 0, *, names: list[str] | None = None,
                 files: dict[str, Path] | None = None, config: SettleConfig = SettleConfig()) -> scn.Scene:
    """n objects dropped onto the clutter region and settled (C MuJoCo), reproducible from seed.

    Args:
      n: objects in the world.
      seed: the world's seed (its objects, then each attempt's drop).
      names: library objects to draw from (default: all but two_cubes); ignored with `files`.
      files: {label: mesh file} to draw from instead (user meshes, prepared by `user_object`).
      config: the settling.

    Returns:
      the settled Scene, its `settle` stats measured at the end (attempts counted).

    Raises:
      ValueError: no drop settled in `config.max_attempts`.
    """
    files = dict(files) if files else library_files(names)
    chosen = composition(n, seed, sorted(files))
    for attempt in range(config.max_attempts):
        drop = drop_poses(chosen, files, np.random.default_rng([seed, attempt]), config)
        res = settle_mujoco(drop, config)
        if res.settled:
            stats = dataclasses.replace(res.stats, attempts=attempt + 1)
            return scn.Scene(drop_name(n, seed), res.objects, stats)
    raise ValueError(f"clutter of {n} objects, seed {seed}: no drop came to rest in {config.max_attempts} "
                     f"attempts of {config.max_time:g} s (raise SettleConfig.max_time or max_attempts)")


def drop_clutters(n: int, seeds, *, names=None, files=None, config: SettleConfig = SettleConfig(),
                  threads: int | None = None) -> list[scn.Scene]:
    """`drop_clutter` of every seed, worlds side by side on `threads` (default: every core;
    C MuJoCo's stepping releases the GIL)."""
    seeds = list(seeds)
    workers = max(1, min(threads or os.cpu_count() or 1, len(seeds) or 1))
    one = functools.partial(drop_clutter, n, names=names, files=files, config=config)
    with ThreadPoolExecutor(workers) as pool:
        return list(pool.map(lambda s: one(seed=s), seeds))


__all__ = [
    "LAYOUTS", "Settled", "apply_damping", "drop_clutter", "drop_clutters", "drop_name", "inside",
    "object_speeds", "outcome", "penetration", "reach", "rest_index", "settle_model", "settle_mujoco",
    "window_speed"
]
