"""The `rolling` reranker (grasping/rerankers/rolling.py): top-down grasps across a part low for
their width go after the others. Known answers on analytic boxes and a brute-force footprint."""

import math

import numpy as np

from jaxzms import grasping as grasp
from jaxzms.cloud import shapes
from jaxzms.grasping.planner import PlanContext, PlanScene
from jaxzms.grasping.protocol import GraspSet
from jaxzms.grasping.rerankers import rolling

CFG = grasp.GraspConfig()
DOWN = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # columns: closing x, y, approach -z


def _set(pos, rot, width) -> GraspSet:
    k = len(pos)
    return GraspSet(position=np.asarray(pos, float), rotation=np.asarray(rot, float),
                    width=np.asarray(width, float), score=np.linspace(1, 0.5, k), contact=np.zeros((k, 2)),
                    contacts=np.zeros((k, 2), int), candidates=k, feasible=k, rejected={},
                    cloud=np.zeros((0, 3)), timings={}, type=np.full(k, "antipodal", dtype=object))


def test_wide_low_grasps_go_after_narrow_tall_ones_in_their_own_order(rng):
    flat = shapes.box(20000, (0.07, 0.05, 0.02), center=(0.4, 0.0, 0.01), seed=rng)  # 20 mm tall
    tall = shapes.box(20000, (0.03, 0.03, 0.05), center=(0.6, 0.2, 0.025), seed=rng)  # 50 mm tall
    cloud = np.vstack([flat, tall])
    a = math.radians(20)
    tilt = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]]) @ DOWN
    side = np.array([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]])  # approach along +x: not top-down
    pos = [[0.4, 0.0, 0.01], [0.6, 0.2, 0.025], [0.4, 0.0, 0.01], [0.6, 0.2, 0.025], [0.4, 0.0, 0.01]]
    rot = [DOWN, DOWN, tilt, tilt, side]
    width = [0.07, 0.03, 0.07, 0.03, 0.07]
    g = _set(pos, rot, width)
    h = rolling.footprint_height(g, cloud, CFG)
    # brute force: the highest point over each footprint is the box's top (none for the side
    # grasp, whose closing axis is vertical: no horizontal footprint)
    np.testing.assert_allclose(h, [0.02, 0.05, 0.02, 0.05, 0.0], atol=2e-4)
    risk = rolling.at_risk(g, cloud, CFG)
    assert risk.tolist() == [True, False, True, False, False]  # 20/70 < 0.45; 50/30; the side one untested
    out, info = rolling.rerank(g, PlanScene(cloud.astype(np.float32), np.zeros((0, 3)), PlanContext()), CFG)
    np.testing.assert_array_equal(out.score, g.score[[1, 3, 4, 0, 2]])
    assert info == {"rolling_at_risk": 2}


def test_where_every_grasp_is_at_risk_the_order_is_kept(rng):
    flat = shapes.box(20000, (0.07, 0.06, 0.015), center=(0.4, 0.0, 0.0075), seed=rng)
    k = 4
    pos = np.column_stack([np.full(k, 0.4), np.linspace(-0.02, 0.02, k), np.full(k, 0.0075)])
    g = _set(pos, np.repeat(DOWN[None], k, 0), np.full(k, 0.07))
    out, info = rolling.rerank(g, PlanScene(flat.astype(np.float32), np.zeros((0, 3)), PlanContext()), CFG)
    np.testing.assert_array_equal(out.position, g.position)
    assert info["rolling_at_risk"] == k


def test_the_registry_and_the_planner_run_it(rng):
    from jaxzms.grasping import registry
    from jaxzms.grasping.planner import PlannerConfig, plan

    assert registry.reranker("rolling") is rolling.RERANKER
    cloud = shapes.box(20000, (0.03, 0.05, 0.05), center=(0.4, 0.0, 0.025), seed=rng)
    g, info = plan(cloud, CFG, PlannerConfig(rerank=("rolling",)))
    assert len(g.score) and info["rerank"] == ["rolling"] and "rolling_at_risk" in info
