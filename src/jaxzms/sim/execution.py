"""Grasp execution in MuJoCo: a grasp pose in, a physics outcome out (held or how it failed).

    Scene + grasps (base_link) -> trial model (bench, free objects, physical gripper; MjSpec)
      -> per trial: pose noise, scripted mocap + finger command for every step (NumPy)
      -> physics: C MuJoCo `mujoco.rollout` across cores, or one jitted, vmapped MJX function
      -> sampled states -> contacts (C collision on each sample) -> outcome

Modules: `trial_world` (TrialConfig, the compiled model), `motion` (the scripted trajectory),
`rollouts` (the physics backends), `outcomes` (contacts and the judgement), this one
(`run_trials`).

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

import time
from typing import NamedTuple

import numpy as np

from jaxzms.sim import scene as scn
from jaxzms.sim.motion import initial_qpos, perturb, schedule, trajectory
from jaxzms.sim.outcomes import classify, first_contacts, sample_contacts
from jaxzms.sim.rollouts import BACKENDS, geom_friction, simulate
from jaxzms.sim.trial_world import (
    TrialConfig,
    TrialModel,
    build,
)

FAILURES = ("none", "collision", "empty", "slip", "drop")
"""Outcome strings; "none" is success."""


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
    "FAILURES", "ROTATION_TOLERANCE", "TrialResults", "agreement", "check_rotations", "nearest_object",
    "run_trials"
]
