"""Physics-verified ranking: the best LoCoMo candidates tried in simulation on a collision model
built from the sensed data only, before anything is executed.

    cloud + unknown space (what no view saw free) -> k-means clusters -> one convex hull each
          -> a sensed object (an OBJ of convex components) on the bench
    top-N candidates x seeded pose noise -> grasp trials on it (C MuJoCo rollout, or MJX)
          -> rank by simulated success rate, LoCoMo's score breaking ties

The true mesh is never read: the model is what the camera saw plus what it could not rule out,
so a finger that would sweep into an unseen part meets it here too. Objects take the trials'
default density (what a robot would assume of an unknown part).
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from jaxzms.grasping.protocol import GraspSet, Reranker, take
from jaxzms.sim import execution, meshes
from jaxzms.sim import scene as scn

__all__ = ["RERANKER", "VerifyConfig", "Verified", "rerank", "sensed_parts", "sensed_scene", "verify_grasps"]


@dataclasses.dataclass(frozen=True)
class VerifyConfig:
    """How candidates are verified (SI units).

    Attributes:
      candidates: the best-scored LoCoMo grasps tried in simulation.
      trials: trials per candidate (trial 0 nominal, the rest with the trial protocol's seeded
        pose noise).
      parts: convex parts of the sensed model (k-means clusters of the sensed points).
      unknown_margin: unknown voxels count as object only within this distance of the cloud's
        bounding box in x and y, m (shadows farther out are left to the collision test).
      seed: pose-noise and clustering seed.
    """

    candidates: int = 10
    trials: int = 2
    parts: int = 12
    unknown_margin: float = 0.004
    seed: int = 0

    def __post_init__(self):
        if self.candidates < 1 or self.trials < 1 or self.parts < 1:
            raise ValueError("VerifyConfig needs candidates, trials and parts >= 1")


class Verified(NamedTuple):
    """A verified ranking.

    Attributes:
      grasps: the re-ranked grasps (best first), the `GraspSet` cut to the tried candidates.
      predicted: (K,) simulated success rate of each, in the new order.
      order: (K,) indices into the LoCoMo ranking.
      model_file: the sensed model's OBJ.
      seconds: wall time of building the model and the trials.
    """

    grasps: GraspSet
    predicted: np.ndarray
    order: np.ndarray
    model_file: Path
    seconds: float


def _kmeans(points: np.ndarray, k: int, seed: int, iters: int = 20) -> np.ndarray:
    """(N,) cluster labels of plain Lloyd k-means (k-means++ seeding)."""
    rng = np.random.default_rng(seed)
    k = min(k, len(points))
    centres = [points[rng.integers(len(points))]]
    for _ in range(1, k):
        d2 = np.min(((points[:, None] - np.asarray(centres)[None]) ** 2).sum(-1), axis=1)
        centres.append(points[rng.choice(len(points), p=d2 / d2.sum())] if d2.sum() > 0 else points[0])
    c = np.asarray(centres)
    for _ in range(iters):
        label = np.argmin(((points[:, None] - c[None]) ** 2).sum(-1), axis=1)
        c = np.array([points[label == j].mean(0) if np.any(label == j) else c[j] for j in range(k)])
    return np.argmin(((points[:, None] - c[None]) ** 2).sum(-1), axis=1)


def sensed_parts(cloud, unknown, config: VerifyConfig = VerifyConfig()) -> list[meshes.Mesh]:
    """Convex parts of the sensed object: the cloud and the unknown voxels over its footprint,
    clustered, one convex hull per cluster (base_link, metres)."""
    import trimesh

    cloud = np.asarray(cloud, float)
    unknown = np.asarray(unknown, float).reshape(-1, 3)
    lo, hi = cloud[:, :2].min(0) - config.unknown_margin, cloud[:, :2].max(0) + config.unknown_margin
    keep = np.all((unknown[:, :2] >= lo) & (unknown[:, :2] <= hi), axis=1)
    pts = np.concatenate([cloud, unknown[keep]])
    label = _kmeans(pts, config.parts, config.seed)
    parts = []
    for j in np.unique(label):
        sel = pts[label == j]
        if len(sel) < 4:
            continue
        try:
            hull = trimesh.convex.convex_hull(sel)
        except Exception:  # flat or degenerate cluster: no volume
            continue
        if hull.volume > 1e-9:
            parts.append((np.asarray(hull.vertices), np.asarray(hull.faces)))
    if not parts:
        raise ValueError("the sensed points span no volume: no model to verify grasps on")
    return parts


def sensed_scene(cloud, unknown, config: VerifyConfig = VerifyConfig(), *,
                 folder: Path | None = None) -> scn.Scene:
    """A one-object scene whose object is `sensed_parts` (written as one OBJ of convex
    components, each its own collision part), placed so that base_link points land where they
    were sensed."""
    parts = sensed_parts(cloud, unknown, config)
    v, f, off = [], [], 0
    for pv, pf in parts:
        v.append(pv)
        f.append(pf + off)
        off += len(pv)
    folder = Path(folder or tempfile.mkdtemp(prefix="jaxzms_sensed_"))
    path = meshes.write_obj(folder / "sensed.obj", (np.concatenate(v), np.concatenate(f)))
    base = scn.BASE_IN_WORLD
    # PlacedObject puts the mesh origin at (x, y, BENCH_TOP_Z + z): base_link's origin in world.
    obj = scn.PlacedObject("sensed", path, (float(base[0]), float(base[1])),
                           z=float(base[2] - scn.BENCH_TOP_Z))
    return scn.Scene("sensed", (obj,))


def verify_grasps(grasps: GraspSet, cloud, unknown, trial_config: execution.TrialConfig,
                  config: VerifyConfig = VerifyConfig(), *, backend: str = "mujoco") -> Verified:
    """Re-rank the best `config.candidates` grasps by their success in simulated trials on the
    sensed model (never the true object); LoCoMo's order breaks ties."""
    t0 = time.perf_counter()
    k = min(config.candidates, len(grasps.score))
    if k < 1:
        raise ValueError("no grasps to verify")
    scene = sensed_scene(cloud, unknown, config)
    res = execution.run_trials(scene, grasps.position[:k], grasps.rotation[:k], grasps.width[:k],
                                trial_config, backend=backend, trials_per_grasp=config.trials,
                                seed=config.seed)
    rate = res.success.reshape(k, config.trials).mean(1)
    order = np.lexsort((np.arange(k), -rate))  # by rate, then LoCoMo's rank
    return Verified(take(grasps, order), rate[order], order, scene.objects[0].mesh_file,
                    time.perf_counter() - t0)


def rerank(grasps: GraspSet, scene, config) -> tuple[GraspSet, dict]:
    """The reranker: the verified candidates first, by simulated success, then the rest in
    LoCoMo's order; info: predicted success rates, seconds, the VerifyConfig."""
    ctx = scene.context
    verify = ctx.setting("verified", VerifyConfig(seed=ctx.seed))
    trial = ctx.trial or execution.TrialConfig(gripper=config.gripper)
    v = verify_grasps(grasps, scene.cloud, scene.unknown, trial, verify)
    rest = np.setdiff1d(np.arange(len(grasps.score)), v.order)
    info = {"predicted_success": v.predicted.tolist(), "verify_s": v.seconds,
            "verify": dataclasses.asdict(verify)}
    return take(grasps, np.concatenate([v.order, rest])), info


def _candidates(context) -> int:
    return context.setting("verified", VerifyConfig()).candidates


RERANKER = Reranker(name="verified", rerank=rerank, candidates=_candidates,
                    description="the best 10 tried first in simulated trials on a model of the sensed cloud "
                                "and unknown space (never the true mesh), ranked by simulated success")
