"""The grasping seam: what flows between a sensed scene, candidate generators, the shared
feasibility tests, rankers and the trials.

    SensedScene (cloud, ZMS, normals; free / unknown space when it exists)
      -> GraspType.generate -> Candidates (one named type, fixed shapes, a valid mask, a reason)
      -> feasibility (tilt, bench, swept-volume collisions: shared by every type)
      -> Ranker.priority -> the feasible candidates in order -> GraspSet (best first)
      -> Reranker.rerank (sees the sensed scene) -> GraspSet
      -> trials (`jaxzms.tasks.trials`) execute any of them: a pose and an opening

`jaxzms.grasping.planner.plan` runs this line for every command. A grasp type is a module
exposing `GRASP_TYPE` (a `GraspType`), a ranker one exposing `RANKER` (a `Ranker`), a reranker
one exposing `RERANKER` (a `Reranker`); `jaxzms.grasping.registry` names them. Nothing here may
read the true meshes: only what was sensed.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from jaxzms.common.rotations import matrix_to_quat_xyzw


class SensedScene(NamedTuple):
    """What a candidate generator may read: the sensed cloud and its features (NumPy).

    Attributes:
      cloud: (N, 3) float32 the cloud after the type's voxel grid, metres, z up.
      valid: (N,) bool.
      shift: (N, 3) its ZMS n_rho at the type's rho; normals: (N, 3) PCA normals (sign-free).
      unknown: (K, 3) centres of the voxels no view saw free and no point occupies
        (`sensing.unknown_space`), when the ranking was given them (`rank_grasps(obstacles=)`;
        the shared collision test already keeps every grasp out of them), else None.
    """

    cloud: np.ndarray
    valid: np.ndarray
    shift: np.ndarray
    normals: np.ndarray
    unknown: object = None


class Candidates(NamedTuple):
    """M candidates of one grasp type, flat, in the cloud's frame (NumPy).

    Attributes:
      centre: (M, 3) grasp centre (between the pad centres); rotation: (M, 3, 3) columns:
        closing axis, y = approach x closing axis, approach.
      width: (M,) pad-to-pad opening at contact, m.
      score: (M,) the type's own quality (LoCoMo's R for the antipodal types; 0 where invalid).
      valid: (M,) passed every test applied so far; reason: (M,) int32 `Reject` value of the
        first failed test (0 where valid).
      contact: (M, 2) per-pad contact scores (C_1, C_2; 0 for a type without them);
        contacts: (M, 2) int points under each pad (0 for a type without them).
      pose_tested: tilt and bench already tested by the generator (else `feasibility` does).
      collision_tested: swept-volume collisions with the cloud already tested (else tested
        lazily, best first).
      obstacles_tested: the unknown space (`SensedScene.unknown`) already tested too, as the
        type's own variant (else the ranking tests it lazily whenever it was given).
      rank_s: seconds the generator took (compile apart where it measured so).
      extra: what the generator keeps for the shared tests (e.g. its compiled kernel parameters).
      tip_shift: (M,) how far each candidate is drawn back from its contacts along the approach,
        m (> 0 for LoCoMo's fingertip grasps); None: all 0.
    """

    centre: np.ndarray
    rotation: np.ndarray
    width: np.ndarray
    score: np.ndarray
    valid: np.ndarray
    reason: np.ndarray
    contact: np.ndarray
    contacts: np.ndarray
    pose_tested: bool = False
    collision_tested: bool = False
    obstacles_tested: bool = False
    rank_s: float = 0.0
    extra: object = None
    tip_shift: np.ndarray | None = None


@dataclasses.dataclass(frozen=True)
class GraspType:
    """A named grasp type: how its candidates come out of a sensed scene.

    Attributes:
      name: the registry's name (also the `type` column of grasps.json and trials.csv).
      description: one line for `jaxzms grasp --list`.
      generate: (SensedScene, GraspConfig, exhaustive) -> Candidates.
      configure: GraspConfig -> the GraspConfig this type runs at (e.g. a finer leaf); identity
        by default.
      retries: (label, GraspConfig overrides) the planner tries, in order, where this type finds
        no grasp at the given settings (antipodal: a finer leaf for thin parts).
      fallbacks: grasp types the planner tries next where this type and its retries find none.
      refinable: its score is LoCoMo's R of the pads' contacts at the pose, so gradient
        refinement (`rerankers.refine`) may move it.
      takes_pushed: it grasps what a push to the bench's edge leaves overhanging, so clearing
        may push where no type finds a grasp.
    """

    name: str
    description: str
    generate: Callable
    configure: Callable = lambda config: config
    retries: tuple = ()
    fallbacks: tuple[str, ...] = ()
    refinable: bool = False
    takes_pushed: bool = False


@dataclasses.dataclass(frozen=True)
class Ranker:
    """A named ranker: (Candidates, GraspConfig) -> (M,) priority, higher first (only valid
    candidates are ever picked; ties keep candidate order).

    Attributes:
      seeded: its order depends on `GraspConfig.seed`, which the planner then sets from its
        context's seed (the random baseline).
    """

    name: str
    description: str
    priority: Callable
    seeded: bool = False


@dataclasses.dataclass(frozen=True)
class Reranker:
    """A named reranker: it reorders (or moves) a ranked set, seeing the sensed scene.

    Attributes:
      rerank: (GraspSet, planner.PlanScene, GraspConfig) -> (GraspSet best first, info dict of
        JSON values for summary.json).
      candidates: PlanContext -> how many ranked grasps it wants to see (the planner ranks at
        least that many).
    """

    name: str
    description: str
    rerank: Callable
    candidates: Callable = lambda context: 0


ARM_WAYPOINTS = ("pregrasp", "grasp", "lift")
"""The waypoints whose joint angles a GraspSet carries (`GraspSet.joints`)."""


@dataclasses.dataclass(frozen=True)
class GraspSet:
    """Ranked grasps of one cloud, best first, in the cloud's frame (NumPy).

    Attributes:
      position: (K, 3) grasp centre, between the pad centres.
      rotation: (K, 3, 3) columns: closing axis, y, approach.
      width: (K,) pad-to-pad distance at contact.
      score: (K,) the generator's score (LoCoMo rank R for the antipodal types).
      contact: (K, 2) C_1, C_2; contacts: (K, 2) points under each pad.
      candidates: candidates scored; feasible: candidates that passed every test.
      rejected: counts by reason name (`Reject`: no_pair, tilt, bench, collision, few_contacts).
      cloud: (N, 3) the cloud that was ranked (after the voxel grid).
      timings: seconds (prepare, rank, compile apart where measured).
      type: (K,) str, each grasp's grasp type (registry name).
      ranker: the ranker that ordered them.
      tip_shift: (K,) how far each grasp is drawn back from its contacts along the approach,
        m: > 0 for a fingertip grasp (`LocomoParams.fingertip`); None: all 0.
      joints: (K, 3, 6) the UR5's joint angles (rad) at each grasp's pre-grasp, grasp and top of
        the lift, as the arm test chose them (`sim.kinematics`); None: not arm-tested.
    """

    position: np.ndarray
    rotation: np.ndarray
    width: np.ndarray
    score: np.ndarray
    contact: np.ndarray
    contacts: np.ndarray
    candidates: int
    feasible: int
    rejected: dict
    cloud: np.ndarray
    timings: dict
    type: np.ndarray | None = None
    ranker: str = "locomo"
    tip_shift: np.ndarray | None = None
    joints: np.ndarray | None = None

    def __post_init__(self):
        if self.type is None:
            object.__setattr__(self, "type", np.full(len(self.score), "antipodal", dtype=object))

    @property
    def quaternion_xyzw(self) -> np.ndarray:
        """(K, 4) rotations as unit quaternions (x, y, z, w), the ROS order."""
        return np.array([matrix_to_quat_xyzw(r) for r in self.rotation]).reshape(-1, 4)

    def pose_columns(self, i: int) -> dict:
        """CSV columns of grasp i that let any reader verify it: quat_xyzw (x y z w, base_link)
        and the arm's joints at pre-grasp, grasp and lift (6 angles each, rad; "" untested),
        space-separated."""
        text = lambda v: " ".join(f"{float(x):.6f}" for x in v)  # noqa: E731
        q = self.joints[i] if self.joints is not None else None
        return {"quat_xyzw": text(self.quaternion_xyzw[i]),
                **{f"joints_{w}_rad": "" if q is None else text(q[k]) for k, w in enumerate(ARM_WAYPOINTS)}}

    def to_json(self, config) -> dict:
        """grasps.json's document (`config`: the GraspConfig it was ranked with)."""
        from jaxzms.grasping.config import HOST_CHOSEN

        rows = []
        for i in range(len(self.score)):
            rot = self.rotation[i]
            rows.append({
                "rank": i + 1, "type": str(self.type[i]), "score": float(self.score[i]),
                "position": self.position[i].tolist(),
                "quaternion_xyzw": self.quaternion_xyzw[i].tolist(),
                "closing_axis": rot[:, 0].tolist(), "approach": rot[:, 2].tolist(),
                "width": float(self.width[i]), "contact_scores": self.contact[i].tolist(),
                "contact_points": self.contacts[i].tolist(),
                "tip_shift": float(self.tip_shift[i]) if self.tip_shift is not None else 0.0,
                **({"joints_rad": dict(zip(ARM_WAYPOINTS, self.joints[i].tolist()))}
                   if self.joints is not None else {}),
            })
        g = dataclasses.asdict(config.gripper)
        cfg = {k: v for k, v in dataclasses.asdict(config).items() if k not in HOST_CHOSEN}
        return {"frame": "base_link", "gripper": g, "config": cfg, "sigma_m": config.sigma_m,
                "normal_radius_m": config.normal_ball, "points": int(len(self.cloud)),
                "candidates": self.candidates, "feasible": self.feasible, "ranker": self.ranker,
                "rejected": self.rejected, "timings_s": self.timings, "grasps": rows}


def take(grasps: GraspSet, order) -> GraspSet:
    """The grasps at `order` (indices into the set), in that order."""
    order = np.asarray(order, int)
    return dataclasses.replace(
        grasps, position=grasps.position[order], rotation=grasps.rotation[order], width=grasps.width[order],
        score=grasps.score[order], contact=grasps.contact[order], contacts=grasps.contacts[order],
        tip_shift=None if grasps.tip_shift is None else grasps.tip_shift[order],
        joints=None if grasps.joints is None else grasps.joints[order],
        type=np.asarray(grasps.type)[order])


def concat(first: GraspSet, *more: GraspSet) -> GraspSet:
    """One set holding `first`'s grasps, then each of `more`'s, in order (the planner's pool of
    several chain entries): candidates, feasible and rejected counts add up, timings add by key;
    the cloud and the ranker are `first`'s."""
    sets = (first, *more)
    if len(sets) == 1:
        return first
    cat = lambda name: np.concatenate([np.asarray(getattr(g, name)) for g in sets])  # noqa: E731
    shifts = [np.zeros(len(g.score)) if g.tip_shift is None else np.asarray(g.tip_shift) for g in sets]
    rejected, timings = {}, {}
    for g in sets:
        for k, v in g.rejected.items():
            rejected[k] = rejected.get(k, 0) + v
        for k, v in g.timings.items():
            timings[k] = timings.get(k, 0.0) + v
    return dataclasses.replace(
        first, position=cat("position").reshape(-1, 3), rotation=cat("rotation").reshape(-1, 3, 3),
        width=cat("width"), score=cat("score"), contact=cat("contact").reshape(-1, 2),
        contacts=cat("contacts").reshape(-1, 2), candidates=sum(g.candidates for g in sets),
        feasible=sum(g.feasible for g in sets), rejected=rejected, timings=timings,
        type=np.concatenate([np.asarray(g.type, dtype=object) for g in sets]),
        tip_shift=None if all(g.tip_shift is None for g in sets) else np.concatenate(shifts),
        joints=None if all(g.joints is None for g in sets) else np.concatenate(
            [np.full((len(g.score), 3, 6), np.nan) if g.joints is None else np.asarray(g.joints)
             for g in sets]))


__all__ = [
    "ARM_WAYPOINTS", "Candidates", "GraspSet", "GraspType", "Ranker", "Reranker", "SensedScene", "concat",
    "take"
]
