"""A push in MuJoCo: the planned push (`jaxzms.grasping.push.PushPlan`) executed by the trial
world's gripper (`trial_world.build`: the same bench, free objects, physical gripper and
contacts as a grasp trial), fingers held open as a fork (or closed, `PushPlan.closed`).

The script, every move minimum-jerk: the objects settle while the gripper waits `rise` above the
push's start; it comes straight down to the start; it moves `distance` along the push at a mean
`speed`; it rises `rise` straight up; everything settles for `hold`. The objects' final poses
are what the push did: `jaxzms.tasks.clearing` judges what was lost off the bench and rescans.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import NamedTuple

import numpy as np

from jaxzms.common.rotations import matrix_to_quat
from jaxzms.sim import scene as scn
from jaxzms.sim.motion import minjerk
from jaxzms.sim.rollouts import simulate
from jaxzms.sim.trial_world import TrialConfig, TrialModel, build


@dataclasses.dataclass(frozen=True)
class PushConfig:
    """The push's script (SI units).

    Attributes:
      rise: the gripper starts and ends this far above the push's height, m.
      descend_speed: mean speed of the moves down and up, m/s.
      speed: mean speed of the push, m/s (slow enough that the part slides, not flies).
      hold: everything settles this long after the gripper has risen, s.
    """

    rise: float = 0.10
    descend_speed: float = 0.2
    speed: float = 0.10
    hold: float = 0.5

    def __post_init__(self):
        for f in ("rise", "descend_speed", "speed", "hold"):
            if not (math.isfinite(getattr(self, f)) and getattr(self, f) > 0):
                raise ValueError(f"PushConfig.{f} must be finite and > 0, got {getattr(self, f)!r}")


class PushResult(NamedTuple):
    """A push's physics.

    Attributes:
      object_pose: (n_objects, 7) every object's pose at the end (world: position, quaternion
        w x y z).
      object_path: (S, n_objects, 3) object positions at every sample (world).
      gripper_path: (S, 3) the gripper's position at every sample (world).
      wall_s: seconds of physics.
    """

    object_pose: np.ndarray
    object_path: np.ndarray
    gripper_path: np.ndarray
    wall_s: float


def push_trajectory(start, direction, distance: float, config: TrialConfig, push: PushConfig = PushConfig()):
    """Mocap positions (nstep, 3) of the push (see the module docstring), world."""
    dt, sps = config.timestep, config.steps_per_sample
    phases = [config.settle_time, push.rise / push.descend_speed, distance / push.speed,
              push.rise / push.descend_speed, push.hold]
    steps = [max(sps, math.ceil(p / dt / sps) * sps) for p in phases]
    n = sum(steps)
    t = np.arange(n) + 1
    ends = np.cumsum(steps)
    begin = ends - np.asarray(steps)

    def seg(k):
        return minjerk((t - begin[k]) / steps[k])[:, None]

    start = np.asarray(start, float)
    up = np.array([0.0, 0.0, push.rise])
    d = np.asarray(direction, float) * distance
    return start + up - seg(1) * up + seg(2) * d + seg(3) * up


def run_push(scene: scn.Scene, plan, config: TrialConfig = TrialConfig(), push: PushConfig = PushConfig(),
             *, model: TrialModel | None = None) -> PushResult:
    """Execute `plan` (a `PushPlan`, base_link) on `scene` in C MuJoCo."""
    tm = model or build(scene, config)
    m = tm.model
    start_w = np.asarray(plan.start, float) + scn.BASE_IN_WORLD
    pos = push_trajectory(start_w, plan.direction, plan.distance, config, push)
    quat = np.repeat(matrix_to_quat(np.asarray(plan.rotation, float))[None], len(pos), 0)
    travel = config.gripper.stroke / 2 if plan.closed else 0.0
    ctrl = np.full((len(pos), m.nu), travel)  # the fork (0: open) or closed fingers
    q0 = m.qpos0.copy()
    a = tm.gripper_qpos
    q0[a: a + 3] = pos[0]
    q0[a + 3: a + 7] = quat[0]
    q0[tm.finger_qpos] = travel
    t0 = time.perf_counter()
    qpos = simulate(tm, q0[None], pos[None], quat[None], ctrl[None], config, backend="mujoco", nthread=1)[0]
    wall = time.perf_counter() - t0
    poses = np.stack([qpos[:, adr: adr + 7] for adr in tm.object_qpos], axis=1)  # (S, n, 7)
    return PushResult(poses[-1], poses[..., :3], qpos[:, a: a + 3], wall)


__all__ = ["PushConfig", "PushResult", "push_trajectory", "run_push"]
