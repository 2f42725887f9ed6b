"""A random feasible grasp: the baseline (experiment 11's `random`). Every feasible candidate is
equally likely; the order is seeded by `GraspConfig.seed`, so a run is repeatable."""

from __future__ import annotations

import numpy as np

from jaxzms.grasping.protocol import Ranker


def priority(candidates, config) -> np.ndarray:
    return np.random.default_rng(config.seed).random(len(candidates.score))


RANKER = Ranker(name="random", priority=priority, seeded=True,
                description="a seeded uniform order of the feasible candidates (the score ignored)")


__all__ = [
    "RANKER", "priority"
]
