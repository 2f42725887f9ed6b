"""The grasp trial's scripted motion: the minimum-jerk schedule of pre-grasp, approach, close,
lift, shake and hold, the mocap and finger command for every step, and the seeded pose noise."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from jaxzms.common.rotations import axis_angle_to_matrix, matrix_to_quat
from jaxzms.sim.trial_world import (
    TrialConfig,
    TrialModel,
)

# --------------------------------------------------------------------------------------------
# The scripted trajectory


class Schedule(NamedTuple):
    """Phase boundaries of a trial, in samples (a sample = `steps_per_sample` steps).

    Attributes:
      phases: name -> (first sample, end sample) half-open, in order.
      nsample: samples in a trial; nstep: physics steps.
    """

    phases: dict
    nsample: int
    nstep: int

    def end(self, phase: str) -> int:
        """Index of the last sample of `phase`."""
        return self.phases[phase][1] - 1


def _samples(seconds: float, config: TrialConfig) -> int:
    return max(1, math.ceil(seconds / config.sample_dt - 1e-9))


def minjerk(s):
    """Minimum-jerk profile 0 -> 1 over s in [0, 1] (peak speed 1.875 x the mean): the trials' and
    the pushes' moves."""
    s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10 - 15 * s + 6 * s * s)


MINJERK_PEAK = 1.875
"""Peak / mean speed of a minimum-jerk move."""


def schedule(config: TrialConfig) -> Schedule:
    """The phase boundaries of `config`'s protocol."""
    g, p = config.gripper, config.physics
    a = config.shake_amplitude
    shake_leg = MINJERK_PEAK * a / config.shake_speed if a > 0 else 0.0  # a 0 -> A leg
    durations = [
        ("settle", config.settle_time),
        ("approach", config.pregrasp_distance / config.approach_speed),
        ("close", g.stroke / p.close_speed + config.squeeze_time),
        ("lift", config.lift_height / config.lift_speed + config.lift_hold),
        ("shake", 8 * shake_leg),  # x: 0 -> +A -> -A -> 0 (4 legs of A), then y
        ("hold", config.final_hold),
    ]
    phases, t = {}, 0
    for name, seconds in durations:
        n = _samples(seconds, config) if seconds > 0 else 1
        phases[name] = (t, t + n)
        t += n
    return Schedule(phases, t, t * config.steps_per_sample)


def trajectory(position, rotation, config: TrialConfig, sched: Schedule | None = None):
    """Commanded gripper pose and finger command at every step of one trial.

    Args:
      position: (3,) grasp centre, world, m; rotation: (3, 3) grasp frame (columns: closing
        axis, y, approach) in world.

    Returns:
      mocap_pos (nstep, 3), mocap_quat (nstep, 4) w x y z, ctrl (nstep, 2) finger travel, m.
    """
    sched = sched or schedule(config)
    sps, dt = config.steps_per_sample, config.timestep
    t = (np.arange(sched.nstep) + 1) * dt  # state after step i is at time (i + 1) dt
    ph = {k: (a * sps * dt, b * sps * dt) for k, (a, b) in sched.phases.items()}
    pos = np.asarray(position, float)
    rot = np.asarray(rotation, float)
    approach = rot[:, 2]
    pre = pos - config.pregrasp_distance * approach
    out = np.repeat(pre[None], sched.nstep, 0)

    def seg(phase, start, dur):
        t0 = ph[phase][0] + start
        return minjerk((t - t0) / dur) if dur > 0 else (t >= t0).astype(float)

    s = seg("approach", 0.0, config.pregrasp_distance / config.approach_speed)
    out += s[:, None] * (pos - pre)[None]
    up = seg("lift", 0.0, config.lift_height / config.lift_speed)
    out[:, 2] += config.lift_height * up
    a = config.shake_amplitude
    if a > 0:
        leg = MINJERK_PEAK * a / config.shake_speed
        for axis, first in ((0, 0), (1, 4)):
            legs = [(first, 1, a), (first + 1, 2, -2 * a), (first + 3, 1, a)]  # (leg index, legs, delta)
            for start, n, delta in legs:
                out[:, axis] += delta * seg("shake", start * leg, n * leg)
    quat = np.repeat(matrix_to_quat(rot)[None], sched.nstep, 0)
    g, p = config.gripper, config.physics
    t_close = ph["close"][0]
    ctrl = np.clip((t - t_close) * p.close_speed / 2, 0.0, g.stroke / 2)
    return out, quat, np.repeat(ctrl[:, None], 2, 1)


def perturb(position, rotation, trials: int, config: TrialConfig, seed: int):
    """Poses of `trials` trials of each grasp: trial 0 nominal, the others with seeded noise.

    Args:
      position: (K, 3); rotation: (K, 3, 3).

    Returns:
      (K * trials, 3), (K * trials, 3, 3), grasp-major (trial t of grasp k at k * trials + t).
    """
    position = np.asarray(position, float).reshape(-1, 3)
    rotation = np.asarray(rotation, float).reshape(-1, 3, 3)
    k = len(position)
    rng = np.random.default_rng(seed)
    dp = rng.uniform(-config.position_noise, config.position_noise, (k, trials, 3))
    axis = rng.normal(size=(k, trials, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    angle = np.radians(rng.uniform(-config.rotation_noise_deg, config.rotation_noise_deg, (k, trials)))
    dp[:, 0] = 0.0
    angle[:, 0] = 0.0
    pos = position[:, None] + dp
    rots = np.empty((k, trials, 3, 3))
    for i in range(k):
        for j in range(trials):
            # a small turn about the grasp centre
            rots[i, j] = axis_angle_to_matrix(axis[i, j], angle[i, j]) @ rotation[i]
    return pos.reshape(-1, 3), rots.reshape(-1, 3, 3)


def initial_qpos(tm: TrialModel, position, rotation, config: TrialConfig) -> np.ndarray:
    """(T, nq) start states: objects where the scene puts them, gripper open at the pre-grasp."""
    m = tm.model
    position = np.asarray(position, float).reshape(-1, 3)
    rotation = np.asarray(rotation, float).reshape(-1, 3, 3)
    q = np.repeat(m.qpos0[None], len(position), 0)
    for i in range(len(position)):
        pre = position[i] - config.pregrasp_distance * rotation[i][:, 2]
        a = tm.gripper_qpos
        q[i, a: a + 3] = pre
        q[i, a + 3: a + 7] = matrix_to_quat(rotation[i])
        q[i, tm.finger_qpos] = 0.0
    return q


__all__ = ["MINJERK_PEAK", "Schedule", "initial_qpos", "minjerk", "perturb", "schedule", "trajectory"]
