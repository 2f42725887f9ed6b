"""A trial's contacts and outcome: C collision on each sampled state, the first touch of the
approach, and the judgement (held, or collision, empty, slip, drop) from the contacts."""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from jaxzms.sim.motion import Schedule
from jaxzms.sim.trial_world import (
    PART_BENCH,
    PART_FINGER1,
    PART_FINGER2,
    PART_OBJECT,
    PART_PALM,
    TrialConfig,
    TrialModel,
)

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


__all__ = ["Contacts", "Outcome", "PART_NAMES", "classify", "first_contacts", "part_name", "sample_contacts"]
