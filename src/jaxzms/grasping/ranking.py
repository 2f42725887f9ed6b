"""Grasp ranking on the host: a cloud in, ranked grasps of a named type out.

    cloud -> sense (voxel grid, ZMS at rho, PCA normals) -> GraspType.generate -> Candidates
          -> feasibility (tilt, bench; collisions lazily, best first) -> Ranker.priority
          -> top-k, separated -> GraspSet

`rank_grasps` handles one cloud; `rank_grasps_batch` pads several clouds to one shape and ranks
them in one vmapped call (the GPU path; the antipodal-pair types). Capacities (ball sizes, contact
neighbourhoods) are chosen and grown outside jit, so no result is silently truncated.
"""

from __future__ import annotations

import time

import jax
import numpy as np

import jaxzms.grasping.feasibility as feasibility
import jaxzms.grasping.registry as registry
from jaxzms.common.compile import next_pow2
from jaxzms.grasping.candidates import antipodal
from jaxzms.grasping.config import GraspConfig, selection
from jaxzms.grasping.protocol import GraspSet
from jaxzms.grasping.sensing import features, prepare_cloud, sense


def rank_grasps(points, config: GraspConfig = GraspConfig(), *, top_k: int | None = None,
                min_separation: float | None = None, exhaustive: bool = False,
                grasp_type: str = registry.DEFAULT_TYPES[0], ranker: str = registry.DEFAULT_RANKER,
                obstacles=None, arm=None) -> GraspSet:
    """Rank grasps of one type on one cloud.

    Args:
      points: (N, 3) cloud in a frame whose z is up and whose bench top is z = config.bench_z
        (base_link for `jaxzms scan` outputs).
      config: gripper, rho, candidate, scoring and selection settings (the type's `configure`
        may adjust them: `rim` sets a finer leaf).
      top_k, min_separation: override `config.top_k` / `config.min_separation` (0 keeps the
        exact ranking).
      exhaustive: test every candidate for collision (exact `feasible` and rejection counts).
        By default only the best-ranked are tested, in batches of `COLLISION_BATCH`, until
        top_k pass: the same grasps, with `feasible` counting only tested candidates and
        `rejected["collision_untested"]` the rest (`"arm_untested"` where the type tested
        collisions itself and only the arm test, `arm`, was lazy).
      grasp_type, ranker: registry names (`jaxzms.grasping.registry`).
      obstacles: (K, 3) more points the fingers and the palm must not sweep through, beside
        the cloud: the unknown space of `sensing.unknown_space` (no view saw it free). A
        candidate that meets only these is rejected as `unknown_space`. They are tested on the
        best-ranked candidates lazily, whatever `exhaustive` says (unless the type tested
        them itself: `Candidates.obstacles_tested`, as `edge` does).
      arm: a `TrialConfig` (its pregrasp_distance, lift_height, shake_amplitude): also test that
        the workcell's UR5 executes each grasp's motion, its links clear of the bench, the cloud
        and the obstacles (`feasibility.arm_tester`), lazily on the best-ranked; the GraspSet
        then carries the chosen joints. None: no arm test.

    Returns:
      GraspSet, best first.
    """
    kind, order = registry.grasp_type(grasp_type), registry.ranker(ranker)
    config = kind.configure(config)
    top_k, min_separation = selection(config, top_k, min_separation)
    t0 = time.perf_counter()
    scene = sense(points, config)
    if obstacles is not None and len(obstacles):  # what no view saw free: generators may read it
        scene = scene._replace(unknown=np.asarray(obstacles, np.float32).reshape(-1, 3))
    t1 = time.perf_counter()
    cands = kind.generate(scene, config, exhaustive)
    params = cands.extra if cands.extra is not None else config.params(config.contact_capacity)
    cands = feasibility.pose_tests(cands, params)
    if exhaustive and not cands.collision_tested and len(cands.score):
        hit = feasibility.collider(cands, scene.cloud, scene.valid, params)(np.arange(len(cands.score))) > 0
        reason = np.where(cands.valid & hit, int(feasibility.Reject.COLLISION), cands.reason)
        cands = cands._replace(valid=cands.valid & ~hit, collision_tested=True, reason=reason)
    t2 = time.perf_counter()
    timings = {"features_s": t1 - t0, "rank_s": cands.rank_s or t2 - t1}
    if obstacles is not None and len(obstacles) and not cands.obstacles_tested:
        obstacles = np.asarray(obstacles, np.float32).reshape(-1, 3)
        collide = feasibility.collider(cands, scene.cloud, scene.valid, params, obstacles)
    else:
        collide = (None if cands.collision_tested
                   else feasibility.collider(cands, scene.cloud, scene.valid, params))
    seen = np.asarray(scene.cloud)[np.asarray(scene.valid, bool)]
    arm_test = None if arm is None else feasibility.arm_tester(cands, seen, arm, obstacles)
    result = feasibility.select(cands, order.priority(cands, config), scene.cloud, top_k, min_separation,
                                timings, collide, type_name=kind.name, ranker=order.name, arm=arm_test)
    timings["select_s"] = time.perf_counter() - t2
    timings["total_s"] = time.perf_counter() - t0
    return result


def rank_grasps_batch(clouds: list, config: GraspConfig = GraspConfig(), *, top_k: int | None = None,
                      min_separation: float | None = None, grasp_type: str = registry.DEFAULT_TYPES[0],
                      ranker: str = registry.DEFAULT_RANKER) -> list[GraspSet]:
    """Rank several clouds in one vmapped call (padded to the largest, masked); arguments as
    `rank_grasps`. The grasp type must generate by LoCoMo's antipodal pairs (`antipodal`, `rim`):
    theirs is the batched kernel."""
    kind, order = registry.grasp_type(grasp_type), registry.ranker(ranker)
    if kind.generate is not antipodal.generate:
        raise ValueError(f"grasp type {grasp_type!r} has no batched generator (antipodal pairs only)")
    config = kind.configure(config)
    top_k, min_separation = selection(config, top_k, min_separation)
    if not len(clouds):
        raise ValueError("no clouds to rank")
    prepared = [prepare_cloud(c, config) for c in clouds]
    n = next_pow2(max(len(c) for c in prepared))
    pts = np.zeros((len(prepared), n, 3), np.float32)
    valid = np.zeros((len(prepared), n), bool)
    for b, c in enumerate(prepared):
        pts[b, : len(c)] = c
        valid[b, : len(c)] = True
    t0 = time.perf_counter()
    shift, normal = features(pts, valid, config, batched=True)
    t1 = time.perf_counter()
    g, rank_s, _ = antipodal.run_rank(pts, shift, normal, valid, config, batched=True, collisions=True)
    timings = {"features_s": t1 - t0, "rank_s": rank_s, "scenes": len(prepared)}
    out = []
    for b in range(len(prepared)):
        cands = antipodal.flat(jax.tree.map(lambda a, b=b: a[b], g), collision_tested=True)
        out.append(feasibility.select(cands, order.priority(cands, config), prepared[b], top_k,
                                      min_separation, timings, type_name=kind.name, ranker=order.name))
    return out


__all__ = [
    "rank_grasps", "rank_grasps_batch"
]
