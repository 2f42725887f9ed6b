"""Soft pad windows (kernels.locomo.pose_scores(softness=)) and gradient refinement of grasps
(grasping.refine): the soft score against a float64 NumPy loop, its pose gradient against
central differences, the hard limit, and refinement's known answer on a box: a grasp whose pads
overhang the box's top edge is moved down onto the flat face, scoring better, and stays
feasible."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxzms import grasping as grasp
from jaxzms.cloud import shapes
from jaxzms.grasping.rerankers.refine import RefineConfig, refine_grasps
from jaxzms.kernels.locomo import LocomoParams, pose_scores
from jaxzms.sim.gripper_specs import ROBOTIQ_2F85
from oracles import (
    ball_zms,
    central_differences,
    lowest_finger_point,
    pose_contact_scores,
    soft_pose_contact_scores,
)

SOFT = 5e-4
SIGMA = 1e-3


def _patches(rng, n=600):
    """Two curved patches facing each other across x = 0, 40 mm apart, and a made-up ZMS."""
    yz = rng.uniform([-0.015, -0.025], [0.015, 0.025], (n, 2))
    side = np.where(np.arange(n) % 2 == 0, -1.0, 1.0)
    x = side * (0.02 - 0.6 * yz[:, 0] ** 2 - 0.4 * yz[:, 1] ** 2) + rng.normal(0, 3e-4, n)
    pts = np.column_stack([x, yz]).astype(np.float32)
    shift = rng.normal(0, 1e-3, (n, 3)).astype(np.float32)
    return pts, shift


def _poses(rng, k=3):
    t = rng.uniform(-0.15, 0.15, k)
    rot = np.stack([[[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]] for a in t])
    # x within 1 mm: the hard windows reach 2 mm (clearance) behind the pads, so every pad holds
    # points and no score is 0 for lack of contacts
    centre = rng.uniform([-0.001, -0.003, -0.003], [0.001, 0.003, 0.003], (k, 3))
    return centre, rot, np.full(k, 0.04)


def _score(pts, shift, centre, rot, width, softness):
    params = LocomoParams(gripper=ROBOTIQ_2F85, min_contacts=1)
    ny, nz = ROBOTIQ_2F85.pad_grid()
    pads = np.zeros((2, ny, nz, 3), np.float32)
    sigma_inv = (np.eye(3) / SIGMA**2).astype(np.float32)
    return pose_scores(jnp.asarray(pts), jnp.asarray(shift), jnp.ones(len(pts), bool), centre, rot, width,
                       pads,
                       sigma_inv, params, softness=softness)[0], params


def test_soft_window_scores_match_a_numpy_loop(rng):
    pts, shift = _patches(rng)
    centre, rot, width = _poses(rng)
    got, params = _score(pts, shift, np.float32(centre), np.float32(rot), np.float32(width), SOFT)
    want = soft_pose_contact_scores(pts, shift, centre, rot, width, np.eye(3) / SIGMA**2, ROBOTIQ_2F85,
                                    contact_depth=params.contact_depth, clearance=params.clearance,
                                    weights=params.weights, softness=SOFT)
    assert want.min() > 0.05
    np.testing.assert_allclose(np.asarray(got), want, rtol=2e-4)
    # As the softness goes to 0 the soft score tends to the hard one (eq. 2.8).
    hard = np.asarray(_score(pts, shift, np.float32(centre), np.float32(rot), np.float32(width), 0.0)[0])
    near = np.asarray(_score(pts, shift, np.float32(centre), np.float32(rot), np.float32(width), 1e-7)[0])
    # (a point within ~softness of a window's edge counts about half in the soft score: a knife
    # edge, one point's share, 0.14 % at JAXZMS_TEST_SEED=7157663459974199940)
    np.testing.assert_allclose(near, hard, rtol=3e-3)


def test_soft_score_pose_gradient_matches_central_differences(rng):
    pts, shift = _patches(rng)
    centre, rot, width = _poses(rng, 2)
    params = LocomoParams(gripper=ROBOTIQ_2F85, min_contacts=1)
    kw = dict(contact_depth=params.contact_depth, clearance=params.clearance, weights=params.weights,
              softness=SOFT)
    sig = np.eye(3) / SIGMA**2

    def oracle_c(c):
        return np.sum(soft_pose_contact_scores(pts, shift, c, rot, width, sig, ROBOTIQ_2F85, **kw))

    def oracle_r(r):
        return np.sum(soft_pose_contact_scores(pts, shift, centre, r, width, sig, ROBOTIQ_2F85, **kw))

    def loss(c, r):
        return jnp.sum(_score(pts, shift, c, r, jnp.float32(width), SOFT)[0])

    g_c, g_r = jax.grad(loss, argnums=(0, 1))(jnp.float32(centre), jnp.float32(rot))
    want_c = central_differences(oracle_c, centre, 1e-6)
    want_r = central_differences(oracle_r, rot, 1e-6)
    assert np.abs(want_c).max() > 0.02  # the soft windows give the pose a gradient (hard ones: 0)
    np.testing.assert_allclose(np.asarray(g_c), want_c, atol=2e-3 * np.abs(want_c).max())
    np.testing.assert_allclose(np.asarray(g_r), want_r, atol=2e-3 * np.abs(want_r).max())


@pytest.fixture(scope="module")
def box_grasps():
    """A 40 x 60 x 50 mm box's sensed cloud (no bottom face: the bench hides it), voxelised as
    ranking does, and four grasps across its 40 mm: from straight above at three places along
    y, and one turned 20 degrees about the closing axis, centred 25 mm up its sides."""
    from jaxzms.cloud import drivers
    from jaxzms.grasping.protocol import GraspSet

    size = (0.04, 0.06, 0.05)
    pts = shapes.box(30000, size, center=(0.4, 0.0, size[2] / 2), seed=3)
    cfg = grasp.GraspConfig()
    cloud = drivers.voxel(pts[pts[:, 2] > 1e-4], cfg.voxel_size, check_units=False)
    down = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # columns: closing x, y, approach -z
    a = np.radians(20)
    turn = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    rot = np.stack([down, down, down, turn @ down])
    pos = np.array([[0.4, -0.012, 0.025], [0.4, 0.0, 0.025], [0.4, 0.012, 0.025], [0.4, 0.0, 0.025]])
    k = len(pos)
    g = GraspSet(position=pos, rotation=rot, width=np.full(k, size[0]), score=np.zeros(k),
                 contact=np.zeros((k, 2)), contacts=np.zeros((k, 2), int), candidates=k, feasible=k,
                 rejected={}, cloud=cloud, timings={})
    return g, cfg, size


def test_refinement_moves_an_overhanging_grasp_onto_the_face(box_grasps):
    g, cfg, size = box_grasps
    # Every grasp lifted until its pads' centre line lies on the box's top edge: the upper half
    # of each window overhangs, where the edge's ZMS spoils the contact.
    lift = size[2] - g.position[:, 2]
    start = dataclasses.replace(g, position=g.position + lift[:, None] * np.array([0, 0, 1]))
    refined, info = refine_grasps(start, cfg, RefineConfig())
    assert info.refined.all() and np.all(info.score_after > info.score_before + 0.003), info
    assert np.all(refined.position[:, 2] < start.position[:, 2] - 0.002)  # down, off the edge
    assert np.all(info.moved_m <= RefineConfig().max_shift + 1e-6)
    assert np.all(info.turned_rad <= RefineConfig().max_turn + 1e-5)
    # Refined poses keep the feasibility tests: above the bench, and the score is the hard R there.
    lowest = lowest_finger_point(refined.position, refined.rotation, refined.width, cfg)
    assert lowest.min() > cfg.clearance - 1e-4
    shift, _ = ball_zms(refined.cloud, cfg.radius)
    ny, nz = cfg.gripper.pad_grid()
    want = pose_contact_scores(refined.cloud, shift, refined.position, refined.rotation, refined.width,
                               np.zeros((2, ny, nz, 3)), np.eye(3) / cfg.sigma_m**2, cfg.gripper,
                               contact_depth=cfg.contact_depth, clearance=cfg.clearance, weights=cfg.weights)
    np.testing.assert_allclose(refined.score, want, atol=2e-3)
    # Unknown space 1 mm + clearance below the lowest finger point of the start poses: no pose
    # whose fingers come nearer may be taken; the grasps it holds back stop higher, and those
    # kept as they were say which test their best gain failed.
    low = lowest_finger_point(start.position, start.rotation, start.width, cfg).min() - cfg.clearance - 0.001
    xs = np.arange(0.30, 0.50, 0.002)
    ys = np.arange(-0.10, 0.10, 0.002)
    slab = np.array([(x, y, low) for x in xs for y in ys], np.float32)
    blocked, why = refine_grasps(start, cfg, RefineConfig(), obstacles=slab)
    lowest = lowest_finger_point(blocked.position, blocked.rotation, blocked.width, cfg)
    assert lowest.min() >= low + cfg.clearance - 2e-4
    assert np.any(blocked.position[:, 2] > refined.position[:, 2] + 5e-4)  # the slab held some back
    assert set(why.rejected[~why.refined]) <= {"collision", "unknown_space", "bench", "tilt", "no_gain"}
    assert np.all(why.rejected[why.refined] == "")
    assert np.array_equal(blocked.position[~why.refined], start.position[~why.refined])


def test_refine_config_checks():
    with pytest.raises(ValueError, match="softness"):
        RefineConfig(softness=0)
    with pytest.raises(ValueError, match="steps"):
        RefineConfig(steps=-1)


def test_pose_scores_refuses_bad_arguments_with_clear_errors(rng):
    """A negative or traced softness and a single pose passed without its batch axis raise a
    ValueError naming the argument (not a wrong score, IndexError or TracerBoolConversionError)."""
    pts, shift = _patches(rng, 60)
    centre, rot, width = (np.float32(a) for a in _poses(rng, 2))
    with pytest.raises(ValueError, match="softness must be finite and >= 0"):
        _score(pts, shift, centre, rot, width, -1e-3)
    with pytest.raises(ValueError, match="softness must be a static"):
        jax.jit(lambda s: _score(pts, shift, centre, rot, width, s)[0])(SOFT)
    with pytest.raises(ValueError, match=r"rotation must have shape \(2, 3, 3\)"):
        _score(pts, shift, centre, rot[0], width, 0.0)
    with pytest.raises(ValueError, match=r"width must have shape \(2,\)"):
        _score(pts, shift, centre, rot, np.float32(0.04), 0.0)
    with pytest.raises(ValueError, match=r"centre must have shape \(K, 3\)"):
        _score(pts, shift, centre[0], rot, width, 0.0)
    with pytest.raises(ValueError, match="width must be finite and > 0"):
        _score(pts, shift, centre, rot, -width, 0.0)
    with pytest.raises(ValueError, match="centre must be finite"):
        _score(pts, shift, np.full_like(centre, np.nan), rot, width, 0.0)


def test_refined_arm_tested_grasps_carry_joints_of_their_new_pose():
    """A grasp set from the planner (arm-tested: joints) refined: every grasp's joints put the
    grasp centre, by forward kinematics, on its returned (moved or kept) position."""
    from jaxzms.grasping.planner import PlannerConfig, plan
    from jaxzms.sim import kinematics
    from jaxzms.sim.execution import TrialConfig

    box = shapes.box(8000, (0.05, 0.025, 0.04), center=(0.45, 0.0, 0.02), seed=3)
    cfg = grasp.GraspConfig(voxel_size=0.003, radius=0.012, top_k=3)
    g, _ = plan(box, cfg, PlannerConfig(rerank=("refine",)))
    assert len(g.score) and g.joints is not None
    tool = kinematics.forward(g.joints[:, 1])
    centre = tool[:, :3, 3] + kinematics.FLANGE_TO_GRASP * tool[:, :3, 2]
    assert np.allclose(centre, g.position, atol=1e-5)
    assert np.allclose(tool[:, :3, 2], g.rotation[:, :, 2], atol=1e-5)
    lift = kinematics.forward(g.joints[:, 2])
    assert np.allclose(lift[:, :3, 3] + kinematics.FLANGE_TO_GRASP * lift[:, :3, 2],
                       g.position + [0, 0, TrialConfig().lift_height], atol=1e-5)
