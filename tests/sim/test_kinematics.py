"""The UR5's kinematics (sim/kinematics.py) against C MuJoCo's forward kinematics of the workcell
model, its closed-form inverse against its own forward map on fresh random joint angles, the
links' clearance against brute-force point-to-capsule distances, and known answers of the grasp
motion check: reachable in front of the base, beyond reach far out, a forearm meeting a tall
neighbour, a wrist under the bench."""

import math

import mujoco
import numpy as np
import pytest

from jaxzms.sim import kinematics as kin
from jaxzms.sim import scene as scn
from jaxzms.sim.trial_world import TrialConfig

DOWN = np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])
"""A top-down grasp: closing along x, approach straight down."""


@pytest.fixture(scope="module")
def workcell():
    model = mujoco.MjModel.from_xml_string(scn.mjcf([]))
    return model, mujoco.MjData(model)


def test_forward_kinematics_is_mujocos_for_every_link_and_tool0(workcell, rng):
    model, data = workcell
    adr = [model.joint(n).qposadr[0] for n in scn.UR5_JOINTS]
    tool0 = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tool0")
    for q in rng.uniform(-2 * math.pi, 2 * math.pi, (50, 6)):
        data.qpos[adr] = q
        mujoco.mj_kinematics(model, data)
        frames = kin.link_frames(q)
        for i, name in enumerate(scn.UR5_LINKS):  # body i is DH frame i, turned by joint i
            body = model.body(name).id
            assert np.allclose(frames[i, :3, 3], data.xpos[body] - scn.BASE_IN_WORLD, atol=1e-12)
        t = kin.forward(q)
        assert np.allclose(t[:3, 3], data.site_xpos[tool0] - scn.BASE_IN_WORLD, atol=1e-12)
        assert np.allclose(t[:3, :3], data.site_xmat[tool0].reshape(3, 3), atol=1e-12)


def test_every_inverse_solution_reproduces_its_pose_and_one_is_the_original(rng):
    q = rng.uniform(-math.pi, math.pi, (400, 6))
    pose = kin.forward(q)
    sols = kin.inverse(pose)
    assert sols.shape == (400, 8, 6)
    ok = np.all(np.isfinite(sols), axis=-1)
    assert ok.any(axis=1).all()
    back = kin.forward(np.where(ok[..., None], sols, 0.0))
    pos_err = np.linalg.norm(back[..., :3, 3] - pose[:, None, :3, 3], axis=-1)[ok]
    rot_err = np.abs(back[..., :3, :3] - pose[:, None, :3, :3]).max(axis=(-1, -2))[ok]
    assert pos_err.max() < 1e-7 and rot_err.max() < 1e-7  # the bar: 0.1 mm
    diff = np.abs((sols - q[:, None] + math.pi) % (2 * math.pi) - math.pi).max(-1)
    assert np.all(np.nanmin(np.where(ok, diff, np.inf), axis=1) < 1e-7)
    # Distinct branches: a generic pose has 8 different solutions.
    generic = ok.all(axis=1)
    assert generic.mean() > 0.5
    for s in sols[generic][:20]:
        gaps = np.abs(s[:, None] - s[None]).max(-1) + np.eye(8)
        assert gaps.min() > 1e-6


def test_a_pose_beyond_reach_has_no_solution():
    far = np.eye(4)
    far[:3, 3] = (1.2, 0.0, 0.3)  # the UR5 reaches ~0.85 m
    assert np.all(np.isnan(kin.inverse(far)))


def _segment_distance(points, a, b):
    ab = b - a
    t = np.clip(((points - a) @ ab) / (ab @ ab), 0, 1)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def test_link_clearance_never_exceeds_the_true_gap_and_is_within_the_spacing(rng):
    """Against brute-force point-to-segment distances less the capsules' radii (the camera as
    its sphere): the sampled gap is never larger than the true one, and at most half the
    sample spacing smaller."""
    for q in rng.uniform(-math.pi, math.pi, (10, 6)):
        frames = kin.link_frames(q)
        obstacles = rng.uniform(-0.8, 0.8, (400, 3))
        _, gap = kin.link_clearance(q, obstacles)
        true = []
        for i in range(1, 6):
            axis = _segment_distance(obstacles, frames[i, :3, 3], frames[i + 1, :3, 3])
            true.append(axis - scn.LINK_RADIUS[i])
        centre, radius = kin.camera_sphere()
        cam = (frames[6] @ np.array([*centre, 1.0]))[:3]
        true.append(np.linalg.norm(obstacles - cam, axis=1) - radius)
        exact = np.min(true)
        assert gap <= exact + 1e-12
        assert gap >= exact - 0.5 * kin.SAMPLE_SPACING - 1e-12


def test_a_top_down_grasp_in_front_of_the_base_is_executable_and_its_joints_reach_each_waypoint():
    trial = TrialConfig()
    pos = np.array([[0.4, 0.0, 0.03], [0.45, 0.2, 0.05]])
    check = kin.grasp_motion(pos, np.stack([DOWN, DOWN]), trial)
    assert check.ok.all() and list(check.reason) == ["", ""]
    way = kin.waypoints(pos, np.stack([DOWN, DOWN]), trial)
    for k in range(2):
        tool = kin.forward(check.joints[k])  # (W, 4, 4)
        grasp = tool[:, :3, 3] + kin.FLANGE_TO_GRASP * tool[:, :3, 2]
        assert np.allclose(grasp, way[k], atol=1e-9)
        approach = tool[:, :3, 2]
        assert np.allclose(approach, DOWN[:, 2], atol=1e-9)
        closing = tool[:, :3, 0] * (-1 if check.flip[k] else 1)
        assert np.allclose(closing, DOWN[:, 0], atol=1e-9)
        assert np.abs(np.diff(check.joints[k], axis=0)).max() <= kin.MAX_STEP
    assert kin.GRASP_WAYPOINT == kin.APPROACH_STEPS - 1
    assert np.allclose(way[:, kin.GRASP_WAYPOINT], pos) and np.allclose(
        way[:, kin.LIFT_WAYPOINT], pos + [0, 0, trial.lift_height])


def test_a_grasp_beyond_reach_and_one_whose_forearm_meets_a_tall_neighbour_are_rejected():
    trial = TrialConfig()
    far = kin.grasp_motion(np.array([[0.95, 0.0, 0.03]]), DOWN[None], trial)
    assert not far.ok[0] and far.reason[0] == "reach" and far.branch[0] == -1
    assert np.all(np.isnan(far.joints))
    grasp = np.array([[0.45, 0.0, 0.03]])
    clear = kin.grasp_motion(grasp, DOWN[None], trial)
    assert clear.ok[0]
    # A tall column where this grasp's forearm passes (the chosen path's elbow-to-wrist segment,
    # at the pre-grasp), far from the gripper.
    frames = kin.link_frames(clear.joints[0, 0])
    mid = 0.5 * (frames[2, :3, 3] + frames[3, :3, 3])
    column = np.stack([np.full(40, mid[0]), np.full(40, mid[1]), np.linspace(0.0, mid[2] + 0.1, 40)], 1)
    assert np.linalg.norm(column[:, :2] - grasp[0, :2], axis=1).min() > 0.1
    hit = kin.grasp_motion(grasp, DOWN[None], trial, obstacles=column)
    if hit.ok[0]:  # another branch avoids the column: it must not pass it
        _, gap = kin.link_clearance(hit.joints[0], column)
        assert np.all(gap >= kin.LINK_CLEARANCE)
        assert hit.branch[0] != clear.branch[0] or hit.flip[0] != clear.flip[0]
    else:
        assert hit.reason[0] == "arm_collision"


def test_a_horizontal_grasp_at_the_bench_brings_the_wrist_under_it():
    """Approach along +x with the grasp centre 2 cm up: tool0, 15.6 cm behind it, sits 2 cm up
    too, and the wrist links (radius 4 cm) would cut the bench."""
    side = np.stack([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]], axis=1)
    check = kin.grasp_motion(np.array([[0.5, 0.0, 0.02]]), side[None], TrialConfig())
    assert not check.ok[0] and check.reason[0] == "arm_bench"
    higher = kin.grasp_motion(np.array([[0.5, 0.0, 0.12]]), side[None], TrialConfig())
    assert higher.ok[0]
    with pytest.raises(ValueError, match="proper rotations"):
        kin.grasp_motion(np.array([[0.5, 0.0, 0.12]]), (side * [1, -1, 1])[None], TrialConfig())


def test_the_camera_sphere_holds_mujocos_housing_box(rng):
    """Every corner of the D435 housing geom (C MuJoCo's pose of it) lies in the camera's sphere."""
    model = mujoco.MjModel.from_xml_string(scn.mjcf([]))
    data = mujoco.MjData(model)
    adr = [model.joint(n).qposadr[0] for n in scn.UR5_JOINTS]
    g = model.geom("d435_housing")
    centre, radius = kin.camera_sphere()
    for q in rng.uniform(-math.pi, math.pi, (5, 6)):
        data.qpos[adr] = q
        mujoco.mj_kinematics(model, data)
        signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
        corners = data.geom_xpos[g.id] + (signs * g.size) @ data.geom_xmat[g.id].reshape(3, 3).T
        cam = (kin.forward(q) @ np.array([*centre, 1.0]))[:3] + scn.BASE_IN_WORLD
        assert np.linalg.norm(corners - cam, axis=1).max() <= radius + 1e-9


def test_unknown_space_at_the_robots_own_base_is_not_an_obstacle_but_a_sensed_point_is():
    """Unknown space around the base (what the views cannot see behind the robot) would meet
    the shoulder at every pose: within BASE_RADIUS of the base's axis and under BASE_TOP it is
    the robot itself (`feasibility.arm_obstacles`); a sensed point there stays an obstacle."""
    from jaxzms.grasping.feasibility import arm_obstacles

    grasp = np.array([[0.45, 0.0, 0.03]])
    ring = np.stack([0.04 * np.cos(np.linspace(0, 6, 30)), 0.04 * np.sin(np.linspace(0, 6, 30)),
                     np.full(30, 0.09)], 1)
    assert np.linalg.norm(ring[:, :2], axis=1).max() < kin.BASE_RADIUS
    _, gap = kin.link_clearance(kin.grasp_motion(grasp, DOWN[None], TrialConfig()).joints[0], ring)
    assert np.all(gap < 0)  # the shoulder is there, whatever the pose
    cloud = np.array([[0.45, 0.0, 0.2]])  # a sensed top above the ring
    kept = arm_obstacles(cloud, ring)
    assert len(kept) == 1
    assert kin.grasp_motion(grasp, DOWN[None], TrialConfig(), obstacles=kept[:0]).ok[0]
    assert not kin.grasp_motion(grasp, DOWN[None], TrialConfig(), obstacles=ring).ok[0]
