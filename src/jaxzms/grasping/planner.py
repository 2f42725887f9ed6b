"""The one grasp planner every command calls: VGN's seam, `plan(sensed) -> grasps, info`.

    sensed cloud (+ the views' depth: the space no view saw free)
      -> the grasp types in the configured order, then the retries they declare (`GraspType.
         retries`: other settings of the same type, e.g. antipodal's finer leaf) and the types they
         declare as fallbacks (`GraspType.fallbacks`: antipodal -> pinch), until the entries
         tried leave `pool` grasps (feasible, not within `AVOID_RADIUS` of a grasp that failed):
         their grasps, entry by entry in the chain's order, are the set (pool 1: the first entry
         that leaves one)
      -> the ranker orders its feasible candidates (`rank_grasps`)
      -> the rerankers, in order, reorder the set seeing the sensed scene (`rerankers/`: verified
         physics on a model of the sensed data, gradient refinement, the narrow side first)
      -> the best `config.top_k`

`jaxzms grasp`, `trial`, `trial-sweep` and `clear` all plan through `plan` with a `PlannerConfig`
(`--types`, `--ranker`, `--rerank`, `--fallbacks`, `--occlusion`); their defaults are the
registry's (`registry.PLANNER_DEFAULTS`). Nothing here reads the true objects.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Annotated, NamedTuple

import numpy as np
import tyro

import jaxzms.grasping.registry as registry
from jaxzms.grasping.config import GraspConfig
from jaxzms.grasping.protocol import GraspSet, concat, take
from jaxzms.grasping.ranking import rank_grasps
from jaxzms.grasping.sensing import unknown_space

AVOID_RADIUS = 0.01
"""A grasp whose centre lies within this of a centre in `plan(avoid=)` (a grasp that failed
since the world last changed) is passed over: the ranking would pick it again, m."""


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """How grasps are planned (the same flags on `grasp`, `trial`, `trial-sweep` and `clear`).

    Attributes:
      types: grasp types tried in this order (`jaxzms grasp --list` names them; --type is the same).
      ranker: the ranker ordering each type's feasible candidates.
      rerank: rerankers applied in order to the ranked set (`verified`, `refine`, `rolling`).
      fallbacks: after the listed types, try the retries and fallback types they declare.
      occlusion: reject candidates that sweep space no view saw free (needs the views).
      arm: keep only grasps the workcell's UR5 can execute (pre-grasp, grasp, lift and shake in
        one IK branch within the joint limits, links clear of the bench, the cloud and the unknown
        space: `sim.kinematics`); the grasps carry the chosen joints.
      pool: go on down the chain until this many grasps are found (1: stop at the first entry
        that gives any); a reranker then chooses among the pooled types (`trial`: the verified
        physics sees a lone antipodal grasp beside the pinches).
    """

    types: Annotated[tuple[str, ...], tyro.conf.arg(aliases=("--type",))] = registry.DEFAULT_TYPES
    ranker: str = registry.DEFAULT_RANKER
    rerank: tuple[str, ...] = ()
    fallbacks: bool = True
    occlusion: bool = True
    arm: bool = True
    pool: int = 1

    def __post_init__(self):
        object.__setattr__(self, "types", tuple(self.types))
        object.__setattr__(self, "rerank", tuple(self.rerank))
        if not self.types:
            raise ValueError("the planner needs at least one grasp type")
        if not isinstance(self.pool, int) or self.pool < 1:
            raise ValueError(f"the planner's pool must be an integer >= 1, got {self.pool!r}")
        for name in self.types:
            registry.grasp_type(name)
        registry.ranker(self.ranker)
        for name in self.rerank:
            registry.reranker(name)

    @classmethod
    def for_command(cls, command: str) -> PlannerConfig:
        """The planner a command runs by default (`registry.PLANNER_DEFAULTS`)."""
        return cls(**registry.PLANNER_DEFAULTS[command])


class Entry(NamedTuple):
    """One step of the planner's chain: a grasp type at some settings."""

    type: str
    label: str
    overrides: dict


def chain(config: PlannerConfig) -> list[Entry]:
    """The planner's steps: the listed types, then (with `fallbacks`) each one's declared
    retries, then its declared fallback types not listed (each once, in order), each followed
    by its own retries."""
    steps = [Entry(t, t, {}) for t in config.types]
    if config.fallbacks:
        kinds = [registry.grasp_type(t) for t in config.types]
        steps += [Entry(k.name, f"{k.name}:{label}", dict(over)) for k in kinds for label, over in k.retries]
        seen = set(config.types)
        for k in kinds:
            for f in k.fallbacks:
                if f not in seen:
                    seen.add(f)
                    steps.append(Entry(f, f, {}))
                    retries = registry.grasp_type(f).retries
                    steps += [Entry(f, f"{f}:{label}", dict(over)) for label, over in retries]
    return steps


@dataclasses.dataclass(frozen=True)
class PlanScene:
    """What the rerankers may read: the sensed cloud and the unknown space, never the true
    objects.

    Attributes:
      cloud: (N, 3) the sensed cloud, base_link; unknown: (K, 3) centres of the voxels no view
        saw free (empty without views or occlusion).
      context: `PlanContext` (physics and reranker settings).
    """

    cloud: np.ndarray
    unknown: np.ndarray
    context: object


@dataclasses.dataclass(frozen=True)
class PlanContext:
    """What the rankers and rerankers take beside the cloud.

    Attributes:
      trial: the `jaxzms.sim.execution.TrialConfig` a physics reranker simulates with (None:
        the trials' defaults with the grasp config's gripper).
      seed: seeds what is seeded (a seeded ranker's order, the verification's pose noise).
      settings: reranker name -> its own settings object (`{"verified": VerifyConfig(...)}`);
        a reranker reads `context.setting(name, default)`, so a new one needs no field here.
    """

    trial: object = None
    seed: int = 0
    settings: dict = dataclasses.field(default_factory=dict)

    def setting(self, name: str, default):
        """The settings given for reranker `name`, else `default`."""
        return self.settings.get(name, default)


def not_avoided(grasps: GraspSet, avoid) -> np.ndarray:
    """(K,) bool: grasp centres farther than `AVOID_RADIUS` from every centre in `avoid` (M, 3)."""
    pos = np.asarray(grasps.position).reshape(-1, 3)
    avoid = np.asarray(avoid, float).reshape(-1, 3)
    if not len(avoid) or not len(pos):
        return np.ones(len(pos), bool)
    return np.min(np.linalg.norm(pos[:, None] - avoid[None], axis=2), axis=1) > AVOID_RADIUS


def sensed_unknown(cloud, config: GraspConfig, planner: PlannerConfig, views=None, cloud_config=None):
    """(K, 3) the unknown space of world 0's views (`sensing.unknown_space`), or (0, 3)."""
    if not planner.occlusion or views is None:
        return np.zeros((0, 3), np.float32)
    from jaxzms.cloud.pipeline import CloudConfig

    cc = cloud_config or CloudConfig()
    return unknown_space(cloud, views.depth[0], views.poses[0], cc.intrinsics, config,
                         depth_min=cc.depth_min, depth_max=cc.depth_max)


def plan(cloud, config: GraspConfig = GraspConfig(), planner: PlannerConfig = PlannerConfig(), *,
         views=None, cloud_config=None, avoid=(), context: PlanContext = PlanContext(),
         exhaustive: bool = False) -> tuple[GraspSet, dict]:
    """Plan grasps on a sensed cloud (see the module docstring).

    Args:
      cloud: (N, 3) base_link (z up, bench top at config.bench_z).
      config: the ranking's `GraspConfig` (its top_k: grasps returned).
      planner: types, ranker, rerankers, fallbacks, occlusion.
      views: the scan's `ScanViews` (depth and poses; world 0) for the unknown space.
      cloud_config: the scan's `CloudConfig` (intrinsics, near and far limits).
      avoid: (M, 3) centres of grasps that failed since the world last changed: passed over.
      context: what the rerankers take (`PlanContext`).
      exhaustive: test every candidate for collision (`rank_grasps`).

    Returns:
      (GraspSet best first, at most top_k; info: "stage" (the chain entries that gave the set,
      joined by "+"; "" if none did), "pool" and "arm" (the planner's), "tried" (the entries
      tried), "ranker", "rerank", "unknown_voxels", each reranker's own keys, and
      "unknown_points": the (K, 3) unknown space, not JSON: pop it before writing).
    """
    t0 = time.perf_counter()
    unknown = sensed_unknown(cloud, config, planner, views, cloud_config)
    scene = PlanScene(np.asarray(cloud, np.float32).reshape(-1, 3), unknown, context)
    order = registry.ranker(planner.ranker)
    rerankers = [registry.reranker(name) for name in planner.rerank]
    wide = max([config.top_k, *(r.candidates(context) for r in rerankers)])
    base = dataclasses.replace(config, top_k=wide, **({"seed": context.seed} if order.seeded else {}))
    info = {"ranker": order.name, "rerank": list(planner.rerank), "unknown_voxels": int(len(unknown)),
            "stage": "", "tried": [], "pool": planner.pool, "arm": planner.arm}
    first, found, stages = None, [], []
    arm = None
    if planner.arm:
        from jaxzms.sim.execution import TrialConfig

        arm = context.trial or TrialConfig(gripper=config.gripper)
    for step in chain(planner):
        info["tried"].append(step.label)
        got = rank_grasps(scene.cloud, dataclasses.replace(base, **step.overrides), grasp_type=step.type,
                          ranker=order.name, obstacles=unknown, exhaustive=exhaustive, arm=arm)
        got = take(got, np.flatnonzero(not_avoided(got, avoid)))
        first = got if first is None else first
        if len(got.score):
            found.append(got)
            stages.append(step.label)
            if sum(len(g.score) for g in found) >= planner.pool:
                break
    grasps = concat(*found) if found else first
    info["stage"] = "+".join(stages)
    for r in rerankers if len(grasps.score) else ():
        grasps, extra = r.rerank(grasps, scene, config)
        info.update(extra)
    info["plan_s"] = time.perf_counter() - t0
    info["unknown_points"] = unknown
    return take(grasps, np.arange(min(config.top_k, len(grasps.score)))), info


__all__ = ["AVOID_RADIUS", "Entry", "PlanContext", "PlanScene", "PlannerConfig", "chain", "not_avoided",
           "plan", "sensed_unknown"]
