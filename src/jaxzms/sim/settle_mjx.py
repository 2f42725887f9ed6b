"""Settling many worlds at once in MJX: each world's objects in one pool of free copies, the
batch settled by one jitted, vmapped MJX call (impl "warp" on a GPU), contact buffers checked and
grown; `drop_clutters_mjx` drops and settles every seed's clutter this way."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np

from jaxzms.sim import render
from jaxzms.sim import scene as scn
from jaxzms.sim.contact_buffers import Buffers, run_with_buffers, warp_counts
from jaxzms.sim.drops import composition, drop_poses, library_files
from jaxzms.sim.meshes import mesh_vertices
from jaxzms.sim.pool import Pool, slot_files, world_slots
from jaxzms.sim.settle_config import SettleConfig
from jaxzms.sim.worlds import (
    Settled,
    drop_name,
    inside,
    outcome,
    reach,
    rest_index,
    settle_model,
    window_speed,
)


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


__all__ = [
    "CONTACTS_PER_OBJECT", "PARK_HEIGHT", "default_impl", "drop_clutters_mjx", "mjx_settle_fn",
    "physics_pool", "read_world", "settle_buffers", "settle_mjx"
]
