"""Feasibility tests every grasp type shares, and the selection that applies them lazily.

Tilt (the approach within `max_tilt_deg` of straight down), bench (fingers and palm above the
bench top plus clearance) and swept-volume collisions (the fingers' boxes from the pre-grasp
opening to the contact, and the palm, clear of the sensed cloud) are LoCoMo's own kernels
(`jaxzms.kernels.locomo`) applied to any candidate pose. Swept volumes are tested against the
occupied space (the cloud); unknown space joins once the sensed scene carries it. The arm test
(`arm_tester`, `sim.kinematics.grasp_motion`) asks the workcell's UR5 to execute the trial's
motion (pre-grasp, grasp, lift, shake) in one branch, its links clear of the bench, the cloud and
the unknown space: `reach`, `arm_bench`, `arm_collision`.
"""

from __future__ import annotations

import functools
import math

import jax
import numpy as np

from jaxzms.common.compile import next_pow2
from jaxzms.grasping.protocol import Candidates, GraspSet
from jaxzms.kernels import gripper_sweep, locomo
from jaxzms.kernels.locomo import Reject

REASONS = tuple(r.label for r in Reject if r != Reject.OK)
"""Reject reasons by name, in `Reject` order: no_pair, tilt, bench, collision, few_contacts."""

SAME_ANGLE_DEG = 20.0
"""Two grasps closer than min_separation are one grasp when their closing axes and their
approaches are also within this angle."""

COLLISION_BATCH = 256
"""Candidates tested for collision per step when ranking lazily."""


@functools.cache
def _jitted_pose_tests(params: locomo.LocomoParams):
    def run(centre, rotation, width):
        f = locomo.PairFrames(centre, rotation[:, :, 0], width, rotation[:, :, 2], rotation[:, :, 1])
        yax, zax = rotation[:, None, :, 1], rotation[:, None, :, 2]
        bench, tilt = gripper_sweep.bench_and_tilt(f, yax, zax, params)
        return bench[:, 0], tilt[:, 0]

    return jax.jit(run)


def pose_tests(c: Candidates, params: locomo.LocomoParams) -> Candidates:
    """`c` with tilt and bench applied (LoCoMo's `bench_and_tilt` on each pose) where the
    generator did not; the first failed test wins, as in the kernel."""
    if c.pose_tested or not len(c.score):
        return c._replace(pose_tested=True)
    f32 = np.float32
    bench, tilt = (np.asarray(a) for a in _jitted_pose_tests(params)(
        np.asarray(c.centre, f32), np.asarray(c.rotation, f32), np.asarray(c.width, f32)))
    ok = c.reason == Reject.OK
    reason = c.reason.copy()
    reason[ok & tilt] = Reject.TILT
    reason[ok & ~tilt & bench] = Reject.BENCH
    valid = c.valid & (reason == Reject.OK)
    return c._replace(valid=valid, reason=reason, score=np.where(valid, c.score, 0.0), pose_tested=True)


@functools.cache
def _jitted_collisions(params: locomo.LocomoParams):
    return jax.jit(functools.partial(gripper_sweep.candidate_collisions, params=params))


def collider(c: Candidates, cloud, valid, params: locomo.LocomoParams, obstacles=None):
    """`collide(indices) -> (len,) int` reject reason (0 none, COLLISION with the cloud,
    UNKNOWN_SPACE: with `obstacles` (K, 3) only, the unknown space no view saw free) for
    candidates of `c` (flat indices, any number), in fixed batches of COLLISION_BATCH (the last
    one filled by repeating indices), so it compiles once per shape."""
    fn = _jitted_collisions(params)
    cen = np.asarray(c.centre, np.float32)
    rot, wid = np.asarray(c.rotation, np.float32), np.asarray(c.width, np.float32)
    if obstacles is not None:
        n_obs = next_pow2(max(len(obstacles), 1))
        obs = np.zeros((n_obs, 3), np.float32)
        obs[: len(obstacles)] = obstacles
        obs_valid = np.arange(n_obs) < len(obstacles)

    def batch(idx):
        sel = np.resize(idx, COLLISION_BATCH)
        hit = np.asarray(fn(cloud, valid, cen[sel], rot[sel], wid[sel]))[: len(idx)]
        code = np.where(hit, int(Reject.COLLISION), 0)
        if obstacles is not None:
            unseen = np.asarray(fn(obs, obs_valid, cen[sel], rot[sel], wid[sel]))[: len(idx)]
            code = np.where(~hit & unseen, int(Reject.UNKNOWN_SPACE), code)
        return code

    def collide(idx):
        idx = np.asarray(idx, int)
        if len(idx) <= COLLISION_BATCH:
            return batch(idx)
        step = COLLISION_BATCH
        return np.concatenate([batch(idx[i: i + step]) for i in range(0, len(idx), step)])

    return collide


UNKNOWN_ABOVE = 0.01
"""The arm test counts unknown space only up to this far above the highest sensed point, m."""

ARM_REASONS = {"reach": Reject.REACH, "arm_bench": Reject.ARM_BENCH, "arm_collision": Reject.ARM_COLLISION}


def arm_obstacles(cloud, unknown=None) -> np.ndarray:
    """(M, 3) what the arm's links must keep clear of: the sensed `cloud` (N, 3) and the
    `unknown` space (K, 3) but for two parts of it that are not obstacles: above the highest
    sensed point + `UNKNOWN_ABOVE` (out of the views' frusta or inside their near limit, not
    occluded: every view looks down, so a ray to a voxel above every surface meets none of them,
    and the arm carried the camera through there), and within `kinematics.BASE_RADIUS` of the
    base's axis under `kinematics.BASE_TOP` (what the views cannot see behind the robot's own
    base). Known limit: a part whose top lay inside every view's near limit has no points there,
    and unknown space over its sensed top is dropped with the rest."""
    from jaxzms.sim import kinematics

    pts = np.asarray(cloud, float).reshape(-1, 3)
    if unknown is None or not len(unknown) or not len(pts):
        return pts
    u = np.asarray(unknown, float).reshape(-1, 3)
    robot = (np.hypot(u[:, 0], u[:, 1]) <= kinematics.BASE_RADIUS) & (u[:, 2] <= kinematics.BASE_TOP)
    return np.concatenate([pts, u[(u[:, 2] <= pts[:, 2].max() + UNKNOWN_ABOVE) & ~robot]])


def arm_tester(c: Candidates, cloud, trial, obstacles=None):
    """`test(indices) -> ((n,) Reject codes, (n, 3, 6) joints at pre-grasp, grasp and lift)` of
    candidates `c` executed by the UR5 with `trial`'s motion (`sim.kinematics.grasp_motion`),
    the links kept clear of `cloud` (N, 3) and of the `obstacles` (K, 3: unknown space) up to
    `UNKNOWN_ABOVE` over the cloud's top."""
    from jaxzms.sim import kinematics

    centre = np.asarray(c.centre, float).reshape(-1, 3)
    rot = np.asarray(c.rotation, float).reshape(-1, 3, 3)
    pts = arm_obstacles(cloud, obstacles)

    def test(indices):
        indices = np.asarray(indices, int)
        check = kinematics.grasp_motion(centre[indices], rot[indices], trial, obstacles=pts)
        code = np.array([0 if ok else int(ARM_REASONS[r]) for ok, r in zip(check.ok, check.reason)], np.int32)
        return code, check.joints[:, list(kinematics.RECORDED_WAYPOINTS)]
    return test


def is_duplicate(picked, i, centre, rot, min_separation) -> bool:
    if min_separation <= 0 or not picked:
        return False
    cos_same = math.cos(math.radians(SAME_ANGLE_DEG))
    near = np.linalg.norm(centre[picked] - centre[i], axis=1) < min_separation
    # Closing axes are sign-free (the fingers are alike); approaches are not.
    axis = np.abs(rot[picked][:, :, 0] @ rot[i][:, 0]) > cos_same
    appr = rot[picked][:, :, 2] @ rot[i][:, 2] > cos_same
    return bool(np.any(near & axis & appr))


def select(g: Candidates, priority, cloud: np.ndarray, top_k: int, min_separation: float, timings: dict,
           collide=None, *, type_name: str = "antipodal", ranker: str = "locomo", arm=None) -> GraspSet:
    """Top-k by `priority` (a ranker's). `collide(indices) -> reason codes` (`collider`) tests
    candidates that `g` did not test for collision, best first, in batches, until top_k are
    found (lazy: the same top-k as testing all, for a fraction of the work); `arm(indices)`
    (`arm_tester`) then tests the batch's survivors the same way and gives the picked grasps'
    joints."""
    score = np.asarray(g.score).reshape(-1)
    valid = np.asarray(g.valid).reshape(-1).copy()
    reason = np.asarray(g.reason).reshape(-1).copy()
    order = np.argsort(-np.where(valid, np.asarray(priority, float).reshape(-1), -np.inf), kind="stable")
    order = order[valid[order]]
    centre = np.asarray(g.centre).reshape(-1, 3)
    rot = np.asarray(g.rotation).reshape(-1, 3, 3)
    picked, checked, joints = [], 0, {}
    lazy = collide is not None or arm is not None
    step = COLLISION_BATCH if lazy else max(len(order), 1)
    for start in range(0, len(order), step):
        batch = order[start: start + step]
        if collide is not None:
            code = np.asarray(collide(batch))
            hit = code > 0
            valid[batch[hit]] = False
            reason[batch[hit]] = code[hit]
        if arm is not None and valid[batch].any():
            alive = batch[valid[batch]]
            code, q = arm(alive)
            hit = code > 0
            valid[alive[hit]] = False
            reason[alive[hit]] = code[hit]
            joints.update(zip(alive[~hit].tolist(), q[~hit]))
        checked += len(batch)
        for i in batch:
            if len(picked) >= top_k:
                break
            if valid[i] and not is_duplicate(picked, i, centre, rot, min_separation):
                picked.append(i)
        if len(picked) >= top_k:
            break
    picked = np.asarray(picked, int)
    rejected = {r.label: int(np.sum(reason == r)) for r in Reject if r != Reject.OK}
    if lazy:  # only the tested candidates are known to be feasible
        untested = order[checked:]
        feasible = int(valid.sum() - len(untested))
        # named by the test they were spared: the collision test (and the arm's after it), or
        # only the arm's (the type tested collisions itself)
        rejected["collision_untested" if collide is not None else "arm_untested"] = int(len(untested))
    else:
        feasible = int(valid.sum())
    return GraspSet(
        position=centre[picked], rotation=rot[picked],
        width=np.asarray(g.width).reshape(-1)[picked], score=score[picked],
        contact=np.asarray(g.contact).reshape(-1, 2)[picked],
        contacts=np.asarray(g.contacts).reshape(-1, 2)[picked],
        candidates=int(score.size), feasible=feasible, rejected=rejected, cloud=cloud,
        timings=timings, type=np.full(len(picked), type_name, dtype=object), ranker=ranker,
        tip_shift=None if g.tip_shift is None else np.asarray(g.tip_shift).reshape(-1)[picked],
        joints=None if arm is None else np.array([joints[i] for i in picked]).reshape(-1, 3, 6))


__all__ = [
    "ARM_REASONS", "COLLISION_BATCH", "REASONS", "SAME_ANGLE_DEG", "UNKNOWN_ABOVE", "arm_obstacles",
    "arm_tester", "collider", "is_duplicate", "pose_tests", "select"
]
