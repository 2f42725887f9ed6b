"""Physics-verified ranking: trials on a model built from the sensed points only predict the
outcome on the true object (a cube and a can, whose grasps' answers are known to hold)."""

import dataclasses

import numpy as np
import pytest

from jaxzms import grasping as grasp
from jaxzms.cloud import shapes
from jaxzms.grasping.rerankers import verified
from jaxzms.sim import execution as tr
from jaxzms.sim import scene as scn

AGREEMENT_MIN = 0.8
"""Fraction of grasps whose simulated outcome on the sensed model equals the true one."""

FAST = dataclasses.replace(tr.TrialConfig(), settle_time=0.1, lift_hold=0.1, final_hold=0.1,
                           approach_speed=0.4, lift_speed=0.4)


def _sensed(name, rng):
    """(scene, cloud in base_link without the unseen bottom face) of a library object."""
    sc = scn.single(name)
    x, y = sc.objects[0].xy
    if name == "cube":
        pts = shapes.box(8000, (0.05, 0.05, 0.05), center=(x, y, 0.025), seed=rng)
    else:
        pts = shapes.cylinder(8000, 0.033, 0.122, center=(x, y, 0.0), seed=rng)
    return sc, pts[pts[:, 2] > 1e-4]


@pytest.mark.parametrize("name", ["cube", "soda_can"])
def test_verified_prediction_equals_the_true_outcome(name, rng):
    sc, cloud = _sensed(name, rng)
    g = grasp.rank_grasps(cloud, dataclasses.replace(grasp.GraspConfig(), top_k=5))
    cfg = verified.VerifyConfig(candidates=5, trials=1)
    v = verified.verify_grasps(g, cloud, np.zeros((0, 3)), FAST, cfg)
    assert sorted(v.order.tolist()) == list(range(len(g.score)))
    assert np.all(np.diff(v.predicted) <= 0)  # best predicted first
    true = tr.run_trials(sc, v.grasps.position, v.grasps.rotation, v.grasps.width, FAST)
    assert np.mean(true.success == (v.predicted > 0.5)) >= AGREEMENT_MIN
    assert true.success[0]  # the verified first choice holds on the true object


def test_the_sensed_model_is_built_from_the_points_alone(rng):
    _, cloud = _sensed("cube", rng)
    parts = verified.sensed_parts(cloud, np.zeros((0, 3)), verified.VerifyConfig(parts=6))
    v = np.concatenate([p[0] for p in parts])
    # Its hulls span the sensed box (to the sampling's reach) and nothing beyond it.
    np.testing.assert_allclose(v.min(0), cloud.min(0), atol=1e-6)
    np.testing.assert_allclose(v.max(0), cloud.max(0), atol=1e-6)
    assert 1 <= len(parts) <= 6
