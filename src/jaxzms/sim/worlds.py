"""Batches of worlds: settled clutter, and one pool model that renders many worlds at once.

Settled clutter (`drop_clutter`): a world's objects (drawn once from its seed) are dropped in
seeded random orientations a few centimetres above the clutter region (onto the objects below
where they overlap) and simulated until at rest, in the grasp trials' physics
(`trials.objects_spec`: the same convex parts, masses and friction) with stiffer contacts and
damping (`SettleConfig`). A drop that is not at rest within `max_time`, or loses an object off
the region, is resampled from (seed, attempt): a seed gives the same world every time. C MuJoCo
settles on the CPU (one world per thread); `settle_mjx` settles many worlds in one jitted,
vmapped MJX call (impl "warp" on a GPU).

The pool (`pool_model`): one MjModel of the workcell with, for each mesh file, as many
free-jointed copies as the batch's busiest world needs. `world_qpos` puts one world's objects
in their poses and parks every other copy inside the bench box, where no ray from outside
reaches (a ray meets the box's surface first) and nothing collides (the rendering model has
no contacts). Every world x view is then one row of qpos of one model: `render_pool` renders
them all in one MJX Warp call, or by C MuJoCo rays.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from jaxzms.common.rotations import quat_to_matrix, random_quat
from jaxzms.sim import meshes, render
from jaxzms.sim import scene as scn
from jaxzms.sim.contact_buffers import Buffers, run_with_buffers, warp_counts
from jaxzms.sim.meshes import mesh_vertices
from jaxzms.sim.pool import Pool, slot_files, world_slots
from jaxzms.sim.trial_world import TrialConfig, objects_spec

BENCH_CENTRE, BENCH_HALF = scn.BENCH_CENTRE, scn.BENCH_HALF
"""The bench box (`scene`'s); a pool parks unused copies inside it."""

LAYOUTS = ("drop", "grid")
"""Clutter layouts: 'drop' (settled, `drop_clutter`), 'grid' (upright, apart: `scene.clutter`)."""


@dataclasses.dataclass(frozen=True)
class SettleConfig:
    """How dropped clutter is settled (SI units).

    Attributes:
      trial: the grasp trials' physics that settling runs in (timestep, integrator, friction
        cone, solver; the objects' density, friction, contact impedance and convex parts).
      damping: velocity damping while settling, 1/s: each free joint's damping is this times
        the body's mass (linear) or its mean principal inertia (angular), so rocking and
        rolling die out within seconds. Damping forces vanish at rest, so a rest pose is an
        equilibrium without them too.
      noslip_iterations: MuJoCo's no-slip solver passes per step: soft friction lets loaded
        contacts creep at 1-3 mm/s forever (leaning objects never came to rest below 1 mm/s);
        4 passes stop it (80 % of 15-object drops at rest within 5 s, against 25 % without).
        C MuJoCo and MJX impl "warp" run it; MJX impl "jax" has no no-slip solver and ignores it.
      drop_gap: an object's lowest point starts this far above the bench or the objects under
        it, m.
      placement_tries: spots tried per object for one clear of the objects dropped before it;
        after that it is dropped onto them.
      max_time: a drop not at rest after this much simulated time is resampled, s.
      check_dt: positions are checked every this many simulated seconds (speeds every step).
      rest_speed: at rest: every object's fastest point slower than this at every step of the
        last `rest_time`, m/s.
      rest_time: the window of `rest_speed`, s. A whole window, not samples: a drill chattering
        on its convex parts (10 um, 0.4 s period, up to 6 mm/s) was slow at two samples 50 ms
        apart.
      min_time: no rest before this much simulated time (objects start still, in mid-air), s.
      region_margin: a centre of mass this far outside the clutter region, or below the bench
        top, fails the drop, m.
      max_attempts: drops tried per world before giving up (ValueError).
    """

    trial: TrialConfig = TrialConfig()
    damping: float = 5.0
    noslip_iterations: int = 4
    drop_gap: float = 0.02
    placement_tries: int = 50
    max_time: float = 5.0
    check_dt: float = 0.05
    rest_speed: float = 1e-3
    rest_time: float = 0.2
    min_time: float = 0.2
    region_margin: float = 0.05
    max_attempts: int = 20

    def __post_init__(self):
        for f in ("damping", "drop_gap", "min_time", "region_margin"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"SettleConfig.{f} must be finite and >= 0, got {v!r}")
        for f in ("max_time", "check_dt", "rest_speed", "rest_time"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"SettleConfig.{f} must be finite and > 0, got {v!r}")
        if self.check_dt < self.trial.timestep or self.max_time < self.check_dt:
            raise ValueError("SettleConfig needs timestep <= check_dt <= max_time")
        if self.placement_tries < 1 or self.max_attempts < 1 or self.noslip_iterations < 0:
            raise ValueError("SettleConfig needs placement_tries, max_attempts >= 1, noslip_iterations >= 0")

    @property
    def steps_per_check(self) -> int:
        return max(1, round(self.check_dt / self.trial.timestep))

    @property
    def rest_checks(self) -> int:
        """Consecutive calm checks that make `rest_time`."""
        return max(1, math.ceil(self.rest_time / (self.steps_per_check * self.trial.timestep) - 1e-9))

    @property
    def checks(self) -> int:
        return max(1, math.ceil(self.max_time / (self.steps_per_check * self.trial.timestep) - 1e-9))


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


def drop_clutters_mjx(n: int, seeds, *, names=None, files=None, config: SettleConfig = SettleConfig(),
                      impl: str | None = None) -> list[scn.Scene]:
    """`drop_clutter` of every seed, settled in MJX: each round drops every world that has not
    come to rest yet (its next attempt) and settles the whole batch in one `settle_mjx` call
    (worlds already at rest ride along, so every round has one shape and compiles once).
    Each seed gives the same world every time on one backend; MJX's worlds are not C's."""
    seeds = list(seeds)
    files = dict(files) if files else library_files(names)
    chosen = {s: composition(n, s, sorted(files)) for s in seeds}
    slots = slot_files([scn.Scene("w", tuple(scn.PlacedObject(k, files[k], (0.0, 0.0)) for k in c))
                        for c in chosen.values()])
    done: dict[int, scn.Scene] = {}
    attempts = {s: 0 for s in seeds}
    drops = {s: drop_poses(chosen[s], files, np.random.default_rng([s, 0]), config) for s in seeds}
    for _ in range(config.max_attempts):
        results = settle_mjx([drops[s] for s in seeds], config, impl=impl, slots=slots)
        for s, res in zip(seeds, results):
            if s in done:
                continue
            if res.settled:
                done[s] = scn.Scene(drop_name(n, s), res.objects,
                                    dataclasses.replace(res.stats, attempts=attempts[s] + 1))
            else:
                attempts[s] += 1
                drops[s] = drop_poses(chosen[s], files, np.random.default_rng([s, attempts[s]]), config)
        if len(done) == len(set(seeds)):
            return [done[s] for s in seeds]
    missing = [s for s in seeds if s not in done]
    raise ValueError(f"clutter of {n} objects, seeds {missing}: no drop came to rest in "
                     f"{config.max_attempts} attempts (MJX)")


# --------------------------------------------------------------------------------------------
# Settling many worlds at once in MJX


PARK_HEIGHT = 10.0
"""World height of the physics pool's parked copies, m: far above everything, spaced apart,
held still (frozen every step), so they touch nothing."""


def physics_pool(drops, slots=None) -> tuple[list[tuple[Path, str]], np.ndarray, list[np.ndarray]]:
    """Slots of a batch of drops (`slot_files`, or the given ones) and where each world puts them.

    Returns:
      (slots: (mesh file, name) per slot; start: (W, S, 7) each world's start pose per slot, its
      unused slots parked in a row PARK_HEIGHT up; assign: per world, (n,) the slot of each of
      its objects).
    """
    scenes = [scn.Scene("drop", tuple(d)) for d in drops]
    slots = list(slots) if slots is not None else slot_files(scenes)
    files = tuple(f for f, _ in slots)
    radius = np.array([np.linalg.norm(mesh_vertices(f), axis=1).max() for f, _ in slots])
    gap = 2 * float(radius.max(initial=0.1)) + 0.1
    park = np.zeros((len(slots), 7))
    park[:, 0] = np.arange(len(slots)) * gap
    park[:, 2] = PARK_HEIGHT
    park[:, 3] = 1.0
    start = np.repeat(park[None], len(scenes), 0)
    lookup = Pool(None, files, tuple(n for _, n in slots), np.zeros(len(slots), int), park)
    assign = [world_slots(lookup, sc) for sc in scenes]
    for w, sc in enumerate(scenes):
        for o, k in zip(sc.objects, assign[w]):
            start[w, k] = np.concatenate([o.position, o.orientation])
    return slots, start, assign


_MJX_SETTLE: dict = {}
"""Jitted MJX settling functions by (model key, config, impl): resampling rounds of one pool
compile once."""


CONTACTS_PER_OBJECT = 40
"""Contact capacity per active object that MJX impl "warp" allocates (a settled 15-object pile
had ~285 contacts in C MuJoCo: ~19 per object)."""


def settle_buffers(objects: int) -> Buffers:
    """The first Warp buffers of a settle of up to `objects` active bodies per world."""
    ncon = CONTACTS_PER_OBJECT * objects + 32
    return Buffers(ncon, 4 * ncon)


def mjx_settle_fn(model: mujoco.MjModel, radius, config: SettleConfig, impl: str, *, nworld: int = 1,
                  objects: int = 1, buffers: Buffers | None = None):
    """Jitted, vmapped MJX settling of `model` (free bodies only, e.g. `settle_model`), cached.

    fn(qpos0 (W, nq), active (W, S)) -> (qpos (W, C, nq), speed (W, C), com (W, C, S, 3),
    counts (W, C, 2)) at each of the C checks: positions, the fastest active body over the
    steps since the check before (bound |v| + |w| r, r = `radius` (S,)), centres of mass, the
    most Warp contacts and constraint rows of those steps (`contact_buffers.warp_counts`).
    Inactive bodies are held at their start pose with zero velocity after every step. impl
    "warp" allocates `buffers` (default `settle_buffers(objects)`) for `nworld` worlds.
    """
    import jax
    import jax.numpy as jnp

    from jaxzms.sim.rollouts import model_key

    buffers = buffers or settle_buffers(objects)
    key = (model_key(model), config, impl, np.asarray(radius).tobytes(), nworld, buffers)
    if key in _MJX_SETTLE:
        return _MJX_SETTLE[key]
    mjx = render.quiet_mjx()
    mx = mjx.put_model(model, impl=impl)
    r = jnp.asarray(radius, jnp.float32)

    sizes = buffers.sizes(nworld) if impl == "warp" else {}

    def one(qpos0, active):
        d = mjx.make_data(model, impl=impl, **sizes).replace(qpos=qpos0)
        aq, av = jnp.repeat(active, 7), jnp.repeat(active, 6)

        def step(carry, _):
            d, top, counts = carry
            d = mjx.step(mx, d)
            counts = jnp.maximum(counts, warp_counts(d))
            d = d.replace(qpos=jnp.where(aq, d.qpos, qpos0), qvel=jnp.where(av, d.qvel, 0.0))
            v = d.qvel.reshape(-1, 6)
            speed = jnp.linalg.norm(v[:, :3], axis=1) + jnp.linalg.norm(v[:, 3:], axis=1) * r
            return (d, jnp.maximum(top, jnp.max(jnp.where(active, speed, 0.0))), counts), None

        def check(d, _):
            zero = (jnp.float32(0.0), jnp.zeros(2, jnp.int32))
            (d, top, counts), _ = jax.lax.scan(step, (d, *zero), None, length=config.steps_per_check)
            return d, (d.qpos, top, d.xipos[1:], counts)

        return jax.lax.scan(check, d, None, length=config.checks)[1]

    _MJX_SETTLE[key] = jax.jit(jax.vmap(one))
    return _MJX_SETTLE[key]


def default_impl() -> str:
    """MJX implementation for settling: 'warp' where warp-lang is installed (GPU, or CPU after
    a ~90 s first compile), else 'jax' (which suits only drops of few convex parts:
    `settle_mjx`)."""
    return "warp" if render.warp_available() else "jax"


def settle_mjx(drops, config: SettleConfig = SettleConfig(), *, impl: str | None = None,
               slots=None) -> list[Settled]:
    """Settle many drops (each a tuple of objects at their start poses) in one jitted, vmapped
    MJX call of one physics pool (every world's objects are copies in one model; a world's
    unused copies are parked far away and frozen). Each world's outcome is read as
    `settle_mujoco`'s: the first rest window, unless an object left the region before.

    MJX runs float32 and, with impl "jax", without the no-slip solver: worlds come to rest
    like C MuJoCo's but not in the same poses, except in simple drops (one object). Impl "jax"
    has no broad phase: it collides every pair of convex parts of the pool every step, fine for
    a few parts (the tests' cubes) but not for clutter (2 worlds of 3 objects, ~40 parts, ran
    over 10 minutes on a CPU); impl "warp" (MuJoCo Warp, broad phase and no-slip solver) is
    the batched path, on a GPU (on a CPU it settled those 2 worlds in 45 s, as C MuJoCo did:
    the same rest time, one world losing the same object).
    Penetration is measured by C collision at the final poses. `slots` (`slot_files` of a
    bigger batch) keeps the pool, and so the compiled function, across calls.
    """
    impl = impl or default_impl()
    slots, start, assign = physics_pool(drops, slots)
    active = np.zeros(start.shape[:2], bool)
    for w, k in enumerate(assign):
        active[w, k] = True
    parked = [scn.PlacedObject(n, f, (float(p[0]), float(p[1])), z=float(p[2] - scn.BENCH_TOP_Z))
              for (f, n), p in zip(slots, start[0])]
    model = settle_model(parked, config)
    radius = reach(parked)
    objects = max((len(d) for d in drops), default=1)
    qpos0 = start.reshape(len(drops), -1).astype(np.float32)

    def call(buffers):  # the contact counts checked after the call: grown and rerun on overflow
        *out, counts = mjx_settle_fn(model, radius, config, impl, nworld=len(drops), objects=objects,
                                     buffers=buffers)(qpos0, active)
        return out, counts

    out, _ = run_with_buffers(call, settle_buffers(objects), len(drops), what="MJX-Warp settling")
    qpos, speed, com = (np.asarray(a, float) for a in out)
    times = (np.arange(config.checks) + 1) * config.steps_per_check * config.trial.timestep
    return [read_world(drop, assign[w], qpos[w], speed[w], com[w], times, config, f"mjx-{impl}")
            for w, drop in enumerate(drops)]


def read_world(drop, slot, qpos, speed, com, times, config: SettleConfig, backend: str) -> Settled:
    """One world's `Settled` from an MJX run's checks (qpos (C, 7S), speed (C,), com (C, S, 3))."""
    lost_at = [c for c in range(len(times)) if not inside(com[c, slot], scn.CLUTTER_REGION,
                                                          config.region_margin).all()]
    end = lost_at[0] if lost_at else len(times) - 1
    rest = rest_index(speed[: end + 1], times[: end + 1], config)
    rest = None if rest is not None and lost_at and rest >= lost_at[0] else rest
    i = end if rest is None else rest
    q = np.concatenate([qpos[i, 7 * k: 7 * k + 7] for k in slot])
    model = settle_model(drop, config)
    v = speed[i] if rest is None else window_speed(speed, rest, config)
    return outcome(model, drop, q, com[i, slot], v, times[i], rest is not None, backend)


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


__all__ = [
    "CONTACTS_PER_OBJECT", "DoesNotFit", "LAYOUTS", "PARK_HEIGHT", "POSES", "SINGLE_REGION_HALF",
    "SettleConfig",
    "Settled", "apply_damping", "composition", "default_impl", "drop_clutter", "drop_clutters",
    "drop_clutters_mjx", "drop_name", "drop_poses", "inside", "library_files", "mjx_settle_fn",
    "object_speeds", "outcome", "penetration", "physics_pool", "reach", "read_world", "recentred",
    "rest_index", "rest_single", "resting_object", "settle_buffers", "settle_mjx", "settle_model",
    "settle_mujoco", "settled_object", "start_pose", "window_speed"
]
