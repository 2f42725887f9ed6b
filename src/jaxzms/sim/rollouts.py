"""Physics backends of the grasp trials: both return qpos at every sample, (T, nsample, nq).

C MuJoCo's `mujoco.rollout` across cores, or one jitted, vmapped MJX function (impl "jax", or
"warp": MuJoCo Warp, whose contact buffer is checked after every call and grown on overflow).
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

from jaxzms.sim import gripper_physics as gm
from jaxzms.sim.contact_buffers import Buffers, run_with_buffers, warp_counts
from jaxzms.sim.trial_world import TrialConfig, TrialModel


def pad_geoms(tm: TrialModel) -> np.ndarray:
    """(2,) geom ids of the two pads."""
    return np.array([mujoco.mj_name2id(tm.model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in gm.NAMES.pad_geoms])


def geom_friction(tm: TrialModel, pad_friction) -> np.ndarray:
    """(T, ngeom, 3) the model's geom friction with each trial's pad sliding friction."""
    mu = np.asarray([gm.pad_friction(v) for v in np.ravel(pad_friction)], float)
    out = np.repeat(tm.model.geom_friction[None], len(mu), 0)
    out[:, pad_geoms(tm), 0] = mu[:, None]
    return out


def simulate_mujoco(tm: TrialModel, qpos0, mocap_pos, mocap_quat, ctrl, config: TrialConfig, *,
                    friction=None, nthread: int | None = None, batch: int = 32) -> np.ndarray:
    """C MuJoCo: `mujoco.rollout` over the trials on `nthread` threads (default: every core).

    Args:
      qpos0: (T, nq); mocap_pos (T, nstep, 3); mocap_quat (T, nstep, 4); ctrl (T, nstep, nu).
      friction: (T, ngeom, 3) per-trial geom friction (None: the model's).
      batch: trials per rollout call (bounds the memory of the full state record).

    Returns:
      (T, nsample, nq) qpos at the end of every sample.
    """
    import copy

    from mujoco import rollout

    m = tm.model
    nthread = nthread or os.cpu_count() or 1
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    cspec = (mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_MOCAP_POS
             | mujoco.mjtState.mjSTATE_MOCAP_QUAT)
    qoff = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_TIME)
    nstate = mujoco.mj_stateSize(m, full)
    sps = config.steps_per_sample
    ntrial, nstep = mocap_pos.shape[:2]
    out = np.empty((ntrial, nstep // sps, m.nq))
    models = {}  # one model per distinct friction table
    if friction is not None:
        for i in range(ntrial):
            k = friction[i].tobytes()
            if k not in models:
                mi = copy.copy(m)
                mi.geom_friction[:] = friction[i]
                models[k] = mi
    d = datas[0]
    with rollout.Rollout(nthread=nthread) as runner:
        for lo in range(0, ntrial, batch):
            hi = min(ntrial, lo + batch)
            init = np.empty((hi - lo, nstate))
            for i in range(lo, hi):
                mujoco.mj_resetData(m, d)
                d.qpos[:] = qpos0[i]
                mujoco.mj_getState(m, d, init[i - lo], full)
            control = np.concatenate([ctrl[lo:hi], mocap_pos[lo:hi], mocap_quat[lo:hi]], axis=-1)
            ms = m if friction is None else [models[friction[i].tobytes()] for i in range(lo, hi)]
            state, _ = runner.rollout(ms, datas, init, control, control_spec=cspec)
            out[lo:hi] = state[:, sps - 1:: sps, qoff: qoff + m.nq]
    return out


def model_key(m: mujoco.MjModel) -> str:
    """SHA-256 of a model's binary (MJB): equal for models compiled from the same spec."""
    import hashlib

    buf = np.zeros(mujoco.mj_sizeModel(m), np.uint8)
    mujoco.mj_saveModel(m, None, buf)
    return hashlib.sha256(buf.tobytes()).hexdigest()


_MJX_CACHE: dict = {}
"""Jitted MJX rollouts by (model_key, steps_per_sample): a rebuilt scene does not recompile."""


MJX_CONTACTS_PER_WORLD = 128
"""Contacts MJX impl "warp" allocates per trial world (and 4x as many constraint rows): the
pads, fingers and palm against the object's convex parts and the bench, with room to spare (48,
the default, overflowed and changed outcomes)."""


FIRST_BUFFERS = Buffers(MJX_CONTACTS_PER_WORLD, 4 * MJX_CONTACTS_PER_WORLD)


def mjx_rollout_fn(m: mujoco.MjModel, steps_per_sample: int, impl: str = "jax", nworld: int = 1,
                   per_world_friction: bool = True, buffers: Buffers = FIRST_BUFFERS):
    """The jitted, vmapped MJX trial rollout of model `m`, cached.

    fn(geom_friction (T, ngeom, 3), qpos0 (T, nq), ctrl (T, nstep, nu), mocap_pos (T, nstep, 3),
    mocap_quat (T, nstep, 4)) -> ((T, nstep / steps_per_sample, nq) qpos at every sample,
    float32; (T, 2) the most contacts and constraint rows any step found, `warp_counts`).
    Each trial is one world of the batch: its own start state, trajectory and (with
    `per_world_friction`) pad friction. impl "warp" (MuJoCo Warp: GPU, or Warp's CPU backend)
    allocates `buffers` for `nworld` worlds; the caller checks the counts (`simulate_mjx`).
    """
    key = (model_key(m), steps_per_sample, impl, (nworld, buffers) if impl == "warp" else 0,
           per_world_friction)
    if key in _MJX_CACHE:
        return _MJX_CACHE[key]
    import jax
    import jax.numpy as jnp

    from jaxzms.sim.render import quiet_mjx

    mjx = quiet_mjx()
    mx = mjx.put_model(m, impl=impl)
    sizes = buffers.sizes(nworld) if impl == "warp" else {}

    def one(friction, qpos0, ctrl, mocap_pos, mocap_quat):
        mw = mx.replace(geom_friction=friction) if per_world_friction else mx
        d = mjx.make_data(m, impl=impl, **sizes).replace(qpos=qpos0)

        def step(carry, u):
            d, top = carry
            c, mp, mq = u
            d = mjx.step(mw, d.replace(ctrl=c, mocap_pos=mp[None], mocap_quat=mq[None]))
            return (d, jnp.maximum(top, warp_counts(d))), None

        def sample(carry, us):
            carry, _ = jax.lax.scan(step, carry, us)
            return carry, carry[0].qpos

        us = jax.tree.map(lambda a: a.reshape(-1, steps_per_sample, *a.shape[1:]),
                          (ctrl, mocap_pos, mocap_quat))
        (_, top), qs = jax.lax.scan(sample, (d, jnp.zeros(2, jnp.int32)), us)
        return qs, top

    fn = jax.jit(jax.vmap(one))
    _MJX_CACHE[key] = fn
    return fn


def simulate_mjx(tm: TrialModel, qpos0, mocap_pos, mocap_quat, ctrl, config: TrialConfig, *,
                 friction=None, batch: int | None = None, impl: str = "jax") -> np.ndarray:
    """MJX: one jitted function runs all trials at once (vmap over trials).

    Args and returns as `simulate_mujoco`; `batch` splits very many trials into calls of this
    size (the last padded by repeating its last trial, so it compiles once); impl "jax" or
    "warp" (MuJoCo Warp: after every call its contact counts are checked against the buffers,
    which grow and the call reruns on an overflow, `contact_buffers`). float32 physics.
    """
    ntrial = len(qpos0)
    batch = batch or ntrial
    per_world = friction is not None
    if friction is None:
        friction = np.repeat(tm.model.geom_friction[None], ntrial, 0)
    outs = []
    f32 = np.float32
    buffers = _BUFFERS.get(model_key(tm.model), FIRST_BUFFERS)
    for lo in range(0, ntrial, batch):
        idx = np.minimum(np.arange(lo, lo + batch), ntrial - 1)
        args = tuple(np.asarray(a[idx], f32) for a in (friction, qpos0, ctrl, mocap_pos, mocap_quat))

        def call(bufs, args=args):
            fn = mjx_rollout_fn(tm.model, config.steps_per_sample, impl, nworld=batch,
                                per_world_friction=per_world, buffers=bufs)
            return fn(*args)

        q, buffers = run_with_buffers(call, buffers, batch, what="MJX-Warp trials")
        outs.append(np.asarray(q, float)[: min(batch, ntrial - lo)])
    if impl == "warp":
        _BUFFERS[model_key(tm.model)] = buffers
    return np.concatenate(outs)


_BUFFERS: dict = {}
"""Warp buffers that sufficed, by model: the next call of the model starts there."""


BACKENDS = ("mujoco", "mjx", "mjx-warp")
"""Trial backends: C MuJoCo's rollout on every core, MJX impl "jax", MJX impl "warp"."""


def simulate(tm: TrialModel, qpos0, mocap_pos, mocap_quat, ctrl, config: TrialConfig, *, backend: str,
             friction=None, nthread: int | None = None, batch: int | None = None) -> np.ndarray:
    """(T, nsample, nq) qpos of every trial on `backend` (one of `BACKENDS`)."""
    if backend == "mujoco":
        return simulate_mujoco(tm, qpos0, mocap_pos, mocap_quat, ctrl, config, friction=friction,
                               nthread=nthread, batch=batch or 32)
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    return simulate_mjx(tm, qpos0, mocap_pos, mocap_quat, ctrl, config, friction=friction, batch=batch,
                        impl="warp" if backend == "mjx-warp" else "jax")


__all__ = [
    "BACKENDS", "FIRST_BUFFERS", "MJX_CONTACTS_PER_WORLD", "geom_friction", "mjx_rollout_fn",
    "model_key", "pad_geoms", "simulate", "simulate_mjx", "simulate_mujoco"
]
