"""LoCoMo's rank R (eq. 2.9), as the generator scored it: best contact fit first."""

from __future__ import annotations

import numpy as np

from jaxzms.grasping.protocol import Ranker


def priority(candidates, config) -> np.ndarray:
    return np.asarray(candidates.score, float)


RANKER = Ranker(name="locomo", priority=priority,
                description="LoCoMo rank R = C_1^w1 C_2^w2 (the generator's score), best first")


__all__ = [
    "RANKER", "priority"
]
