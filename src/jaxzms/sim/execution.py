"""Grasp execution in MuJoCo: a grasp pose in, a physics outcome out (held or how it failed).

    Scene + grasps (base_link) -> trial model (bench, free objects, physical gripper; MjSpec)
      -> per trial: pose noise, scripted mocap + finger command for every step (NumPy)
      -> physics: C MuJoCo `mujoco.rollout` across cores, or one jitted, vmapped MJX function
      -> sampled states -> contacts (C collision on each sample) -> outcome

Modules: `trial_world` (TrialConfig, the compiled model), `rollouts` (the physics backends),
this one (the scripted trajectory, contacts, outcomes and `run_trials`).

The protocol (`TrialConfig`, every number a field): the gripper waits open at the pre-grasp pose
`pregrasp_distance` back along the approach while the objects settle; moves along the approach
onto the grasp pose; closes with the force limit and squeezes; lifts `lift_height` straight up;
shakes +-`shake_amplitude` along world x then y at a peak speed of `shake_speed`; holds. Every
move is a minimum-jerk segment, so the commanded accelerations stay finite.

Outcomes, judged from the simulated contacts at the samples (`sample_dt`):
  "collision": before the close, the gripper touches an object or the bench, or the target
               object moves more than `push_tolerance` during the approach;
  "empty":     after the close, the pads do not both touch the target object, or they closed
               past it (opening below `empty_opening`);
  "slip":      after the lift, the target is not held or has not risen `min_lift`;
  "drop":      at the end, the target is not held or is below `min_lift`;
  "none":      success: held by both pads and at least `min_lift` above its resting height.
The target of a grasp is the object nearest its centre. Trial 0 of each grasp runs the nominal
pose; trials 1.. add seeded uniform noise of +-`position_noise` per axis and a rotation of up to
`rotation_noise_deg` about a random axis.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import mujoco
import numpy as np

from jaxzms.common.rotations import axis_angle_to_matrix, matrix_to_quat
from jaxzms.sim import scene as scn
from jaxzms.sim.rollouts import BACKENDS, geom_friction, simulate
from jaxzms.sim.trial_world import (
    PART_BENCH,
    PART_FINGER1,
    PART_FINGER2,
    PART_OBJECT,
    PART_PALM,
    TrialConfig,
    TrialModel,
    build,
)

FAILURES = ("none", "collision", "empty", "slip", "drop")
"""Outcome strings; "none" is success."""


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


# --------------------------------------------------------------------------------------------
# Contacts and outcomes


class Contacts(NamedTuple):
    """Contacts of sampled states (T, S).

    Attributes:
      finger: (T, S, 2) bool, finger 1 / 2 within hold_tolerance of the trial's target object
        (held: both, with the opening above empty_opening).
      gripper_touch: (T, S) bool, any gripper geom penetrating any object or the bench.
      opening: (T, S) pad-to-pad opening, m.
      first_part: (T, 2) int, the parts (`PART_*`: gripper part, then what it touched: bench or
        5 + object k) of the first gripper contact that penetrates, -1 where none ever does.
      first_sample: (T,) int, the sample of that contact, -1 where none.
      first_point: (T, 3) world position of that contact (MuJoCo's contact point), NaN where
        none.
    """

    finger: np.ndarray
    gripper_touch: np.ndarray
    opening: np.ndarray
    first_part: np.ndarray
    first_sample: np.ndarray
    first_point: np.ndarray | None = None


def _first_touch(row, pa, pb, hit, ntrial: int, ns: int):
    """(T, 2) parts, (T,) sample and (T,) contact index (-1: none) of each trial's first
    penetrating gripper contact."""
    first_part = np.full((ntrial, 2), -1, int)
    first_sample = np.full(ntrial, -1, int)
    first_index = np.full(ntrial, -1, int)
    idx = np.flatnonzero(hit)
    order = idx[np.argsort(row[idx], kind="stable")]
    trial, sample = row[order] // ns, row[order] % ns
    _, first = np.unique(trial, return_index=True)
    for i in first:
        t = trial[i]
        first_part[t] = pa[order[i]], pb[order[i]]
        first_sample[t] = sample[i]
        first_index[t] = order[i]
    return first_part, first_sample, first_index


def sample_contacts(tm: TrialModel, qpos: np.ndarray, target: np.ndarray, config: TrialConfig) -> Contacts:
    """Contacts of every sampled state, listed by C MuJoCo's collision detection (the probe
    model, whose gripper margin reports pads within hold_tolerance)."""
    m = tm.probe
    d = mujoco.MjData(m)
    ntrial, ns, _ = qpos.shape
    rows, geoms, dists, points = [], [], [], []
    for i in range(ntrial):
        for j in range(ns):
            d.qpos[:] = qpos[i, j]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            if d.ncon:
                rows.append(np.full(d.ncon, i * ns + j))
                geoms.append(d.contact.geom.copy())
                dists.append(d.contact.dist.copy())
                points.append(d.contact.pos.copy())
    finger = np.zeros((ntrial * ns, 2), bool)
    touch = np.zeros(ntrial * ns, bool)
    first_part = np.full((ntrial, 2), -1, int)
    first_sample = np.full(ntrial, -1, int)
    first_point = np.full((ntrial, 3), np.nan)
    if rows:
        row, geom, dist = np.concatenate(rows), np.concatenate(geoms), np.concatenate(dists)
        pos = np.concatenate(points)
        part = tm.geom_part[geom]  # (C, 2)
        tgt = PART_OBJECT + np.asarray(target)[row // ns]
        for a, b in ((0, 1), (1, 0)):
            pa, pb = part[:, a], part[:, b]
            grip = (pa >= PART_PALM) & (pa <= PART_FINGER2)
            hit = grip & (pb >= PART_BENCH) & (dist < 0)
            np.logical_or.at(touch, row, hit)
            fp, fs, fi = _first_touch(row, pa, pb, hit, ntrial, ns)
            earlier = (fs >= 0) & ((first_sample < 0) | (fs < first_sample))
            first_part[earlier], first_sample[earlier] = fp[earlier], fs[earlier]
            first_point[earlier] = pos[fi[earlier]]
            for k in range(2):
                np.logical_or.at(finger[:, k], row, (pa == PART_FINGER1 + k) & (pb == tgt))
    finger = finger.reshape(ntrial, ns, 2)
    touch = touch.reshape(ntrial, ns)
    opening = config.gripper.stroke - qpos[..., tm.finger_qpos[0]] - qpos[..., tm.finger_qpos[1]]
    return Contacts(finger, touch, opening, first_part, first_sample, first_point)


PART_NAMES = {PART_PALM: "palm", PART_FINGER1: "finger1", PART_FINGER2: "finger2", PART_BENCH: "bench"}


def part_name(part: int, target: int | None = None) -> str:
    """A `geom_part` value as a word: palm, finger1, finger2, bench, target (the trial's target
    object) or object_K; "" for -1 (none)."""
    if part < 0:
        return ""
    if part >= PART_OBJECT:
        k = part - PART_OBJECT
        return "target" if target is not None and k == target else f"object_{k}"
    return PART_NAMES.get(int(part), "other")


def first_contacts(contacts: Contacts, target, sample_time):
    """((T,) "gripper part>what it touched" of each trial's first penetrating gripper contact,
    "" if none; (T,) its time, s, NaN if none)."""
    first = np.array([f"{part_name(a)}>{part_name(b, target[i])}" if a >= 0 else ""
                      for i, (a, b) in enumerate(contacts.first_part)], dtype=str)
    at = np.where(contacts.first_sample >= 0, sample_time[np.maximum(contacts.first_sample, 0)], np.nan)
    return first, at


class Outcome(NamedTuple):
    """`classify`'s verdict per trial (T,).

    Attributes:
      failure: str, one of `FAILURES` ("none": held after the lift and the shake).
      lift_height: target's final height above its resting height, m.
      push: the target's travel during the settle + approach, m.
      approach_contact: a gripper geom penetrated an object or the bench during the approach.
      clean: success with no approach contact and push <= push_tolerance (the strict rate).
    """

    failure: np.ndarray
    lift_height: np.ndarray
    push: np.ndarray
    approach_contact: np.ndarray
    clean: np.ndarray


def classify(tm: TrialModel, qpos: np.ndarray, contacts: Contacts, target: np.ndarray,
             config: TrialConfig, sched: Schedule) -> Outcome:
    """Outcome of each trial from its sampled states and contacts, as the field judges it
    (VGN, GIGA, GraspDataGen): success = the target still between both pads and at least
    `min_lift` up at the end of the lift and at the end (after the shake). A touch or a push on
    the approach does not fail a trial that holds; it is recorded (`approach_contact`, `push`)
    and makes the stricter `clean` rate. A failed trial is `collision` when the approach
    touched something or pushed the target more than `push_tolerance` (the approach knocked
    it, so it was not held), else empty (nothing between the pads after the close), slip
    (lost in the lift) or drop (lost in the shake).
    """
    ntrial = len(qpos)
    adr = tm.object_qpos[target]
    obj = np.stack([qpos[i, :, adr[i]: adr[i] + 3] for i in range(ntrial)])  # (T, S, 3)
    s_rest = sched.end("settle")
    s_app = sched.end("approach")
    s_close = sched.end("close")
    s_lift = sched.end("lift")
    rest = obj[:, s_rest]
    push = np.linalg.norm(obj[:, s_app] - rest, axis=-1)
    rise = obj[:, :, 2] - rest[:, None, 2]
    held = contacts.finger.all(-1) & (contacts.opening > config.empty_opening)
    touched = contacts.gripper_touch[:, : s_app + 1].any(-1)
    knocked = touched | (push > config.push_tolerance)
    failure = np.full(ntrial, "none", dtype=object)
    lost_end = ~held[:, -1] | (rise[:, -1] < config.min_lift)
    failure[lost_end] = "drop"
    lost_lift = ~held[:, s_lift] | (rise[:, s_lift] < config.min_lift)
    failure[lost_lift] = "slip"
    failure[~held[:, s_close]] = "empty"
    failed = failure != "none"
    failure[failed & knocked] = "collision"
    return Outcome(failure.astype(str), rise[:, -1], push, touched, ~failed & ~knocked)


# --------------------------------------------------------------------------------------------
# The public entry point


class TrialResults(NamedTuple):
    """Outcomes of T = K x trials_per_grasp trials (NumPy), grasp-major.

    Attributes:
      grasp: (T,) index of the grasp (its rank - 1); trial: (T,) trial index (0: nominal pose).
      success: (T,) bool; failure: (T,) str, one of `FAILURES`.
      lift_height_m: (T,) target's final height above its resting height, m.
      push_m: (T,) target's travel during the approach, m.
      approach_contact: (T,) bool, a gripper geom touched an object or the bench on the way in.
      clean: (T,) bool, success with no approach contact and no push (the strict rate).
      first_contact: (T,) str, "gripper part>what it touched" of the first penetrating gripper
        contact (e.g. "finger1>target", "palm>bench"), "" if none; first_contact_s: (T,) its
        time, s (NaN if none).
      opening_m: (T,) pad-to-pad opening after the close, m.
      target: (T,) index of the target object in the scene.
      grasp_position: (T, 3) grasp centre used (with noise), base_link, m.
      grasp_rotation: (T, 3, 3) grasp frame used, base_link.
      final_object_pose: (T, 7) target position (world, m) and quaternion (w x y z) at the end.
      sample_time: (S,) s; gripper_pose: (T, S, 7) gripper body pose (world);
      object_pose: (T, S, n_objects, 7) object poses (world); held: (T, S) both pads on target.
      phases: phase name -> (first sample, end sample).
      backend: 'mujoco' or 'mjx'; wall_s: seconds of physics; classify_s: seconds of contact
        listing and classification.
      first_contact_point: (T, 3) where the first penetrating gripper contact was, base_link,
        m (NaN if none).
      first_contact_in: (T,) str, where that point lay on the sensed data
        (`jaxzms.tasks.trials.attribute_first_contacts`: sensed, unknown, unsensed, moved,
        bench; "" if none), or None until attributed.
    """

    grasp: np.ndarray
    trial: np.ndarray
    success: np.ndarray
    failure: np.ndarray
    lift_height_m: np.ndarray
    push_m: np.ndarray
    approach_contact: np.ndarray
    clean: np.ndarray
    first_contact: np.ndarray
    first_contact_s: np.ndarray
    opening_m: np.ndarray
    target: np.ndarray
    grasp_position: np.ndarray
    grasp_rotation: np.ndarray
    final_object_pose: np.ndarray
    sample_time: np.ndarray
    gripper_pose: np.ndarray
    object_pose: np.ndarray
    held: np.ndarray
    phases: dict
    backend: str
    wall_s: float
    classify_s: float
    first_contact_point: np.ndarray | None = None
    first_contact_in: np.ndarray | None = None


ROTATION_TOLERANCE = 1e-3
"""Largest |R^T R - I| entry and |det R - 1| accepted for a grasp rotation."""


def check_rotations(rotation) -> None:
    """Raise ValueError unless every (3, 3) is a proper rotation (right-handed, orthonormal)."""
    r = np.asarray(rotation, float)
    err = np.abs(np.einsum("kji,kjl->kil", r, r) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(r)
    bad = np.flatnonzero((err > ROTATION_TOLERANCE) | (np.abs(det - 1) > ROTATION_TOLERANCE))
    if len(bad):
        raise ValueError(f"grasp rotation {int(bad[0])} is not a proper rotation (columns: closing axis, "
                         f"y = approach x closing axis, approach): det {det[bad[0]]:.3f}")


def nearest_object(tm: TrialModel, position_world: np.ndarray) -> np.ndarray:
    """(T,) index of the object whose surface lies nearest each grasp centre (world; a k-d tree
    per object, so memory stays linear in trials and points)."""
    from scipy.spatial import cKDTree

    best = np.zeros(len(position_world), int)
    dist = np.full(len(position_world), np.inf)
    for k, obj in enumerate(tm.scene.objects):
        dk = cKDTree(obj.world_vertices(tm.object_vertices[k])).query(np.asarray(position_world, float))[0]
        better = dk < dist
        best[better], dist[better] = k, dk[better]
    return best




def run_trials(scene: scn.Scene, position, rotation, width=None, config: TrialConfig = TrialConfig(), *,
               backend: str = "mujoco", trials_per_grasp: int = 1, seed: int = 0,
               pad_friction=None, model: TrialModel | None = None, nthread: int | None = None,
               batch: int | None = None) -> TrialResults:
    """Execute grasps in MuJoCo and classify each trial.

    Args:
      scene: the scanned scene (its objects become free bodies).
      position: (K, 3) grasp centres, base_link (world - (0, 0, 1)), m.
      rotation: (K, 3, 3) grasp frames (columns: closing axis, y, approach), base_link.
      width: (K,) LoCoMo contact widths, m (recorded only: the gripper always opens to its stroke).
      config: protocol and physics.
      backend: 'mujoco' (C MuJoCo rollout on every core), 'mjx' (jitted, vmapped MJX impl
        "jax") or 'mjx-warp' (the same with MuJoCo Warp: GPUs).
      trials_per_grasp: trials per grasp; trial 0 is the nominal pose.
      seed: pose-noise seed.
      pad_friction: (K,) or scalar pad friction per grasp, overriding config.physics.pad_friction
        (worlds that differ in friction run in one batch on either backend).
      model: a `build(scene, config)` to reuse (else built here).
      nthread: rollout threads (mujoco); batch: trials per call (mjx: all at once by default).

    Returns:
      TrialResults, grasp-major.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if trials_per_grasp < 1:
        raise ValueError(f"trials_per_grasp must be >= 1, got {trials_per_grasp!r}")
    position = np.asarray(position, float).reshape(-1, 3)
    rotation = np.asarray(rotation, float).reshape(-1, 3, 3)
    if len(position) != len(rotation):
        raise ValueError("position and rotation must have one row per grasp")
    check_rotations(rotation)
    if len(position) == 0:
        raise ValueError("no grasps to try")
    tm = model or build(scene, config)
    sched = schedule(config)
    pos_b, rot_b = perturb(position, rotation, trials_per_grasp, config, seed)
    pos_w = pos_b + scn.BASE_IN_WORLD
    ntrial = len(pos_w)
    traj = [trajectory(pos_w[i], rot_b[i], config, sched) for i in range(ntrial)]
    mocap_pos = np.stack([t[0] for t in traj])
    mocap_quat = np.stack([t[1] for t in traj])
    ctrl = np.stack([t[2] for t in traj])
    qpos0 = initial_qpos(tm, pos_w, rot_b, config)
    friction = None
    if pad_friction is not None:
        mu = np.broadcast_to(np.asarray(pad_friction, float), (len(position),))
        friction = geom_friction(tm, np.repeat(mu, trials_per_grasp))
    t0 = time.perf_counter()
    qpos = simulate(tm, qpos0, mocap_pos, mocap_quat, ctrl, config, backend=backend, friction=friction,
                    nthread=nthread, batch=batch)
    wall = time.perf_counter() - t0
    t1 = time.perf_counter()
    target = nearest_object(tm, pos_w)
    contacts = sample_contacts(tm, qpos, target, config)
    verdict = classify(tm, qpos, contacts, target, config, sched)
    classify_s = time.perf_counter() - t1
    sample_time = (np.arange(sched.nsample) + 1) * config.steps_per_sample * config.timestep
    first, first_s = first_contacts(contacts, target, sample_time)
    a = tm.gripper_qpos
    obj_pose = np.stack([qpos[..., adr: adr + 7] for adr in tm.object_qpos], axis=2)
    final = obj_pose[np.arange(ntrial), -1, target]
    k = len(position)
    return TrialResults(
        grasp=np.repeat(np.arange(k), trials_per_grasp), trial=np.tile(np.arange(trials_per_grasp), k),
        success=verdict.failure == "none", failure=verdict.failure, lift_height_m=verdict.lift_height,
        push_m=verdict.push, approach_contact=verdict.approach_contact, clean=verdict.clean,
        first_contact=first, first_contact_s=first_s,
        opening_m=contacts.opening[:, sched.end("close")], target=target,
        grasp_position=pos_b, grasp_rotation=rot_b, final_object_pose=final,
        sample_time=sample_time, gripper_pose=qpos[..., a: a + 7], object_pose=obj_pose,
        held=contacts.finger.all(-1),
        phases=dict(sched.phases), backend=backend, wall_s=wall, classify_s=classify_s,
        first_contact_point=contacts.first_point - scn.BASE_IN_WORLD)


def agreement(a: TrialResults, b: TrialResults) -> float:
    """Fraction of trials whose outcome strings are equal (the same trials in the same order)."""
    if a.failure.shape != b.failure.shape:
        raise ValueError("the two results must hold the same trials")
    return float(np.mean(a.failure == b.failure))


__all__ = [
    "Contacts", "FAILURES", "MINJERK_PEAK", "Outcome", "PART_NAMES", "ROTATION_TOLERANCE", "Schedule",
    "TrialResults", "agreement", "check_rotations", "classify", "first_contacts", "initial_qpos",
    "minjerk", "nearest_object", "part_name", "perturb", "run_trials", "sample_contacts", "schedule",
    "trajectory"
]
