"""Narrow side first: top-down grasps that close across a part low for their width are passed
over while others are left (experiment 19).

Two flat pads squeezing a smooth part meet it at two points, and the grasp is second-order
unstable to rolling about the pads' y axis when the contact curvature radii sum to less than the
width (Howard and Kumar, "On the stability of grasped objects", IEEE T-RA 1996). Measured in
the trials' physics, grasps centred on flat smooth parts held in 12 of 12 directions where the
part's height over the grasp's width was >= 0.45, and in 2-5 of 12 where it was <= 0.32 (an
ellipsoid, flat stones); the verified reranker's model (convex hulls: flat facets, area
contacts) does not see it. The cloud does not tell a smooth side from a flat one reliably under
the D435's noise, so the test is the ratio alone: a grasp is at risk when its approach is within
`VERTICAL_DEG` of straight down and the highest sensed point over its pads' footprint stands
less than `H_OVER_W` x its width above the bench. At-risk grasps keep their order among
themselves, after the others (none is dropped: where every grasp is at risk, the order is the
ranker's).
"""

from __future__ import annotations

import math

import numpy as np

from jaxzms.grasping.protocol import GraspSet, Reranker, take

H_OVER_W = 0.45
"""Least height of the part over the grasp's width for a top-down grasp not to be at risk."""

VERTICAL_DEG = 30.0
"""Grasps approaching within this angle of straight down are tested (the edge type's pitched
approach and steeply tilted ones are not)."""

CANDIDATES = 20
"""Ranked grasps it asks to see: room for grasps not at risk behind those that are."""


def footprint_height(grasps: GraspSet, cloud, config) -> np.ndarray:
    """(K,) the highest cloud point over each grasp's pads' footprint (|y| <= pad_width / 2,
    |x| <= width / 2 + open_margin in the grasp's frame, horizontal), less the bench's height;
    0 where no point is or the closing axis is vertical."""
    pts = np.asarray(cloud, np.float64).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    out = np.zeros(len(grasps.score))
    g = config.gripper
    for i, (p, r, w) in enumerate(zip(grasps.position, grasps.rotation, grasps.width)):
        x = np.array([r[0, 0], r[1, 0], 0.0])
        n = np.linalg.norm(x)
        if n < 1e-9 or not len(pts):
            continue
        x /= n
        y = np.array([-x[1], x[0], 0.0])
        rel = pts - p
        foot = (np.abs(rel @ y) <= g.pad_width / 2) & (np.abs(rel @ x) <= w / 2 + config.open_margin)
        if foot.any():
            out[i] = max(pts[foot, 2].max() - config.bench_z, 0.0)
    return out


def at_risk(grasps: GraspSet, cloud, config) -> np.ndarray:
    """(K,) bool: top-down grasps across a part lower than `H_OVER_W` x their width."""
    down = -np.asarray(grasps.rotation)[:, 2, 2] >= math.cos(math.radians(VERTICAL_DEG))
    width = np.maximum(np.asarray(grasps.width, float), 1e-9)
    return down & (footprint_height(grasps, cloud, config) < H_OVER_W * width)


def rerank(grasps: GraspSet, scene, config) -> tuple[GraspSet, dict]:
    """The grasps not at risk first, then those at risk, each in the order given."""
    risk = at_risk(grasps, scene.cloud, config) if len(grasps.score) else np.zeros(0, bool)
    order = np.concatenate([np.flatnonzero(~risk), np.flatnonzero(risk)])
    return take(grasps, order), {"rolling_at_risk": int(risk.sum())}


RERANKER = Reranker(name="rolling", rerank=rerank, candidates=lambda context: CANDIDATES,
                    description="top-down grasps across a part low for their width (height < 0.45 x "
                                "width: they roll out of flat pads) after the others")

__all__ = ["CANDIDATES", "H_OVER_W", "RERANKER", "VERTICAL_DEG", "at_risk", "footprint_height", "rerank"]
