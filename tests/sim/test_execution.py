"""Grasp trials: outcomes judged from simulated contact, MJX against C MuJoCo, mass oracles."""

import csv
import dataclasses
import json
import math

import mujoco
import numpy as np
import pytest

from jaxzms.sim import execution as tr
from jaxzms.sim import gripper_physics as gm
from jaxzms.sim import meshes, motion, outcomes, rollouts
from jaxzms.sim import physics_objects as po
from jaxzms.sim import scene as scn
from jaxzms.sim.gripper_specs import ROBOTIQ_2F85

WIDTH_TOL = 0.002
"""Pad opening on a held box vs the box's width, m (contact softness and weld sag)."""
LIFT_TOL = 0.01
"""Lift of a held object vs the commanded lift, m."""
FORCE_REL_TOL = 0.1
"""Pad normal force vs the grip force limit, relative."""
MASS_REL_TOL = 1e-9
"""Mesh mass properties vs the analytic solid (a box is exact in floating point)."""
CYLINDER_REL_TOL = 0.01
"""A 256-gon prism vs the analytic cylinder (polygon area deficit 1e-4)."""
AGREEMENT_MIN = 0.95
"""Fraction of trials on which MJX and C MuJoCo must give the same outcome."""

BOX = (0.05, 0.12, 0.05)
"""The test box: 5 cm across x (fits the 85 mm stroke), 12 cm along y (does not)."""
DOWN_X = np.column_stack([[1, 0, 0], [0, -1, 0], [0, 0, -1]]).astype(float)
"""Top-down grasp closing along world x (columns: closing axis, y = z x x, approach)."""
DOWN_Y = np.column_stack([[0, 1, 0], [1, 0, 0], [0, 0, -1]]).astype(float)
"""Top-down grasp closing along world y (across the 12 cm side)."""

FAST = tr.TrialConfig(
    settle_time=0.1, approach_speed=0.4, squeeze_time=0.15, lift_speed=0.4, lift_hold=0.1,
    shake_amplitude=0.03, final_hold=0.1, physics=dataclasses.replace(gm.GripperPhysics(), close_speed=0.3))
"""The protocol at twice the speeds and half the pauses (same contacts and forces): 2.4 s."""


@pytest.fixture(scope="module")
def box_scene(tmp_path_factory):
    path = meshes.write_obj(tmp_path_factory.mktemp("trial_box") / "box.obj", meshes.box(BOX))
    return scn.Scene("box", (scn.PlacedObject("box", path, (0.4, 0.0)),))


def _cases():
    """(name, position base_link, rotation, pad friction, expected outcome)."""
    centre = [0.4, 0.0, BOX[2] / 2 + 0.005]
    beside = [0.4, BOX[1] / 2 + ROBOTIQ_2F85.pad_width / 2 + 0.03, centre[2]]  # pads 3 cm clear of the box
    return [
        ("held", centre, DOWN_X, 1.0, "none"),
        ("beside", beside, DOWN_X, 1.0, "empty"),
        ("frictionless", centre, DOWN_X, 0.0, "slip"),
        ("too_wide", centre, DOWN_Y, 1.0, "collision"),
    ]


def _run(scene, backend, config=FAST):
    cases = _cases()
    return tr.run_trials(scene, [c[1] for c in cases], [c[2] for c in cases], None, config, backend=backend,
                         pad_friction=[c[3] for c in cases])


@pytest.fixture(scope="module")
def box_results(box_scene):
    return _run(box_scene, "mujoco")


def test_box_grasped_across_its_faces_is_held(box_results):
    r = box_results
    assert r.failure[0] == "none" and r.success[0]
    assert abs(r.opening_m[0] - BOX[0]) < WIDTH_TOL  # the pads stop on the box's faces
    assert abs(r.lift_height_m[0] - FAST.lift_height) < LIFT_TOL
    assert r.held[0, -1]


def test_grasp_beside_the_box_is_empty(box_results):
    assert box_results.failure[1] == "empty"
    assert box_results.opening_m[1] < WIDTH_TOL  # closed on nothing


def test_frictionless_pads_slip(box_results):
    r = box_results
    assert r.failure[2] == "slip"
    assert abs(r.opening_m[2] - BOX[0]) < WIDTH_TOL  # it was squeezed, then slid out
    assert r.lift_height_m[2] < FAST.min_lift


def test_object_wider_than_the_stroke_is_not_grasped(box_results):
    assert BOX[1] > ROBOTIQ_2F85.stroke
    assert box_results.failure[3] == "collision"  # the fingers land on its top
    assert not box_results.success[3]


@pytest.mark.slow
def test_mjx_agrees_with_c_mujoco(box_scene, box_results):
    r = _run(box_scene, "mjx")
    assert tr.agreement(r, box_results) >= AGREEMENT_MIN
    assert list(r.failure) == [c[4] for c in _cases()]


def test_the_target_is_the_object_whose_surface_is_nearest(box_scene):
    """A grasp at the box's centre targets the box, 25 mm from its faces, not a can beside it
    whose surface is 37 mm away: nearer than the box's corners (69 mm), its only vertices."""
    can = scn.object_dir() / "soda_can.obj"
    box = box_scene.objects[0]
    scene = scn.Scene("box_and_can", (box, scn.PlacedObject("soda_can", can, (0.47, 0.0))))
    tm = tr.build(scene, FAST)
    centre = np.array([[0.4, 0.0, 1.0 + BOX[2] / 2]])
    corner = np.min(np.linalg.norm(box.world_vertices(meshes.box(BOX)[0]) - centre, axis=1))
    can_points = scene.objects[1].world_vertices(tm.object_vertices[1])
    can_surface = np.min(np.linalg.norm(can_points - centre, axis=1))
    assert BOX[0] / 2 < can_surface < corner  # the case the vertices alone get wrong
    assert tr.nearest_object(tm, centre).tolist() == [0]
    assert tr.nearest_object(tm, centre + [0.05, 0, 0]).tolist() == [1]


def test_grip_force_is_the_servo_limit(box_scene):
    """Both pads press on a squeezed box with the force limit (the contact oracle:
    mj_contactForce summed over each pad's contacts)."""
    cfg = FAST
    tm = tr.build(box_scene, cfg)
    m, d = tm.model, mujoco.MjData(tm.model)
    pos = np.array([0.4, 0.0, 1.0 + BOX[2] / 2 + 0.005])
    mp, mq, ctrl = motion.trajectory(pos, DOWN_X, cfg)
    d.qpos[:] = motion.initial_qpos(tm, pos[None], DOWN_X[None], cfg)[0]
    for i in range((motion.schedule(cfg).end("close") + 1) * cfg.steps_per_sample):
        d.ctrl[:] = ctrl[i]
        d.mocap_pos[0], d.mocap_quat[0] = mp[i], mq[i]
        mujoco.mj_step(m, d)
    pads = rollouts.pad_geoms(tm)
    normal = np.zeros(2)
    f = np.zeros(6)
    for c_id in range(d.ncon):
        c = d.contact[c_id]
        for k in range(2):
            if pads[k] in c.geom:
                mujoco.mj_contactForce(m, d, c_id, f)
                normal[k] += f[0]
    assert np.allclose(np.abs(d.actuator_force), cfg.physics.grip_force, rtol=FORCE_REL_TOL)
    assert np.allclose(normal, cfg.physics.grip_force, rtol=FORCE_REL_TOL)


def test_gripper_model_matches_the_preset():
    g, p = ROBOTIQ_2F85, gm.GripperPhysics()
    m = gm.gripper_spec(g, p).compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    n = gm.NAMES
    gid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name) for name in n.pad_geoms]
    for k in range(2):
        np.testing.assert_allclose(2 * m.geom_size[gid[k]], [g.finger_thickness, g.pad_width, g.pad_height])
    inner = [d.geom_xpos[gid[0]][0] + g.finger_thickness / 2, d.geom_xpos[gid[1]][0] - g.finger_thickness / 2]
    np.testing.assert_allclose(inner, [-g.stroke / 2, g.stroke / 2], atol=1e-12)  # open at the stroke
    jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in n.joints]
    np.testing.assert_allclose(m.jnt_range[jid].sum(1), g.stroke / 2)
    np.testing.assert_allclose(m.actuator_forcerange, [[-p.grip_force, p.grip_force]] * 2)
    fingers = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in n.fingers]
    np.testing.assert_allclose(m.body_mass[fingers], p.finger_mass)
    assert 20.0 <= p.grip_force <= 235.0  # the 2F-85's range


def test_mass_is_volume_times_density():
    size, rho = np.array([0.03, 0.05, 0.08]), 850.0
    v, f = meshes.box(size)
    props = po.mass_properties(v, f, rho)
    mass = rho * np.prod(size)
    assert math.isclose(props.mass, mass, rel_tol=MASS_REL_TOL)
    np.testing.assert_allclose(props.com, [0, 0, size[2] / 2], atol=1e-15)
    x, y, z = size
    box_inertia = mass / 12 * np.array([y * y + z * z, x * x + z * z, x * x + y * y])
    np.testing.assert_allclose(np.diag(props.inertia), box_inertia, rtol=MASS_REL_TOL)
    r, h = 0.033, 0.12
    v, f = meshes.revolve(np.array([(0, 0), (r, 0), (r, h), (0, h)]), 256)
    props = po.mass_properties(v, f, rho)
    mass = rho * math.pi * r * r * h
    assert math.isclose(props.mass, mass, rel_tol=CYLINDER_REL_TOL)
    cylinder = [mass * (3 * r * r + h * h) / 12] * 2 + [mass * r * r / 2]
    np.testing.assert_allclose(np.diag(props.inertia), cylinder, rtol=CYLINDER_REL_TOL)


def test_object_body_gets_the_mesh_mass(box_scene):
    tm = tr.build(box_scene, FAST)
    expected = FAST.objects.density_of("box") * np.prod(BOX)
    assert math.isclose(tm.model.body_mass[tm.object_body[0]], expected, rel_tol=1e-6)
    assert math.isclose(tm.object_mass[0], expected, rel_tol=1e-6)


def test_convex_components_need_no_decomposition(tmp_path):
    """two_cubes is two convex boxes: two parts, each its cube's 8 corners."""
    path = meshes.write_obj(tmp_path / "two.obj", meshes.two_cubes())
    parts = po.convex_parts(path, po.ObjectPhysics(decomposition="auto", cache_dir=str(tmp_path / "cache")))
    assert len(parts) == 2 and all(len(p) == 8 for p in parts)
    cached = po.convex_parts(path, po.ObjectPhysics(decomposition="auto", cache_dir=str(tmp_path / "cache")))
    assert all(np.array_equal(a, b) for a, b in zip(parts, cached))


def test_without_coacd_a_concave_part_falls_back_to_its_hull(tmp_path, monkeypatch):
    """The mug: a concave cup (one hull, with a warning) and its handle's 8 convex boxes."""
    monkeypatch.setattr(po, "coacd_available", lambda: False)
    path = meshes.write_obj(tmp_path / "mug.obj", meshes.mug())
    with pytest.warns(UserWarning, match="convex hull"):
        parts = po.convex_parts(path, po.ObjectPhysics(cache_dir=str(tmp_path / "cache")))
    assert len(parts) == 9 and sum(len(p) == 8 for p in parts) == 8


def test_left_handed_rotation_is_refused(box_scene):
    with pytest.raises(ValueError, match="proper rotation"):
        tr.run_trials(box_scene, [[0.4, 0, 0.03]], [DOWN_X * [1, -1, 1]], None, FAST)


def test_write_trials(box_results, box_scene, tmp_path):
    from jaxzms.tasks import trials

    paths = trials.write_trials(tmp_path / "out", box_results, None, {"scene": "box"}, config=FAST,
                               scene=box_scene)
    rows = list(csv.DictReader(open(paths["trials_csv"])))
    assert [r["failure"] for r in rows] == list(box_results.failure)
    assert set(trials.CSV_COLUMNS) <= set(rows[0])
    s = json.loads(paths["summary_json"].read_text())
    assert s["success_at_1"] == 1.0 and s["failures"]["empty"] == 1 and s["scene"] == "box"
    assert s["success_at_k"] == 0.25 and s["parameters"]["physics"]["grip_force"] == FAST.physics.grip_force
    assert paths["plot"].read_bytes()[:4] == b"\x89PNG"
    z = np.load(paths["trajectories"])
    assert z["gripper_pose"].shape[:2] == z["held"].shape and z["object_pose"].shape[2] == 1
    assert not [p for p in (tmp_path / "out").iterdir() if p.name.startswith(".")]  # no temp files left


def test_soda_can_scanned_ranked_and_held():
    """End to end: scan the can, rank by LoCoMo, execute the best grasp with the default protocol."""
    from jaxzms.cloud import pipeline
    from jaxzms.grasping import GraspConfig, rank_grasps
    from jaxzms.sim import scan as sim_scan

    cfg = pipeline.CloudConfig()
    sc = scn.single("soda_can")
    views = sim_scan.render_views([sc], cfg)
    cloud, _ = pipeline.run_scan_clouds(views.depth, views.poses, 0.001, 0.008, cfg)
    points = cloud.points[0][cloud.valid[0]]
    gs = rank_grasps(points, GraspConfig(num_anchors=64), top_k=1)
    r = tr.run_trials(sc, gs.position, gs.rotation, gs.width, tr.TrialConfig())
    assert r.failure[0] == "none", r.failure
    assert abs(r.opening_m[0] - 2 * 0.033) < 2 * WIDTH_TOL  # the can's diameter between the pads


def _verdict(touch_at: int | None, push: float, held_until: int | None):
    """classify on one synthetic trial: the target rests, then rises with the lift; the gripper
    touches something at sample `touch_at` of the approach; the pads hold it from the close
    until sample `held_until` (None: to the end)."""
    sched = motion.schedule(FAST)
    ns = sched.nsample
    qpos = np.zeros((1, ns, 7))
    qpos[0, :, 3] = 1.0
    s_app, s_close = sched.end("approach"), sched.end("close")
    qpos[0, s_app:, 0] = push  # pushed along x during the approach
    lift0, lift1 = sched.phases["lift"]
    qpos[0, lift0:lift1, 2] = np.linspace(0, FAST.lift_height, lift1 - lift0)
    qpos[0, lift1:, 2] = FAST.lift_height
    touch = np.zeros((1, ns), bool)
    if touch_at is not None:
        touch[0, touch_at] = True
    finger = np.zeros((1, ns, 2), bool)
    finger[0, s_close: held_until] = True
    contacts = outcomes.Contacts(finger, touch, np.full((1, ns), 0.05), np.full((1, 2), -1), np.full(1, -1))
    tm = type("TM", (), {"object_qpos": np.array([0])})()
    return outcomes.classify(tm, qpos, contacts, np.array([0]), FAST, sched)


def test_a_brush_on_the_approach_that_still_holds_is_a_success():
    """As VGN / GIGA judge: held after the lift and the shake is a success, whatever touched on
    the way in; the touch and the push are recorded and only the clean rate counts them."""
    s_app = motion.schedule(FAST).end("approach")
    v = _verdict(touch_at=s_app - 2, push=0.015, held_until=None)
    assert v.failure.tolist() == ["none"]
    assert v.approach_contact.tolist() == [True] and not v.clean[0]
    assert v.push[0] == pytest.approx(0.015)
    clean = _verdict(touch_at=None, push=0.0, held_until=None)
    assert clean.failure.tolist() == ["none"] and clean.clean.tolist() == [True]
    # The same touch on a trial that then loses the object: the approach knocked it.
    lift_end = motion.schedule(FAST).end("lift")
    assert _verdict(touch_at=s_app - 2, push=0.015, held_until=lift_end - 3).failure.tolist() == ["collision"]
    assert _verdict(touch_at=None, push=0.0, held_until=lift_end - 3).failure.tolist() == ["slip"]


def test_the_library_decompositions_are_shipped_and_match_the_meshes():
    """scenes/convex holds each library mesh's decomposition under its current name (a mesh
    changed without `python scenes/make_objects.py` fails here), so a fresh clone reads them
    instead of running CoACD for minutes."""
    from jaxzms.sim import meshes, physics_objects

    for name in meshes.OBJECTS:
        path = scn.object_dir() / f"{name}.obj"
        shipped = physics_objects.SHIPPED_DIR / physics_objects.cache_name(path)
        assert shipped.is_file(), f"{name}: run python scenes/make_objects.py"
        with np.load(shipped) as z:
            assert int(z["count"]) >= 1 and all(z[f"part_{k}"].shape[1] == 3 for k in range(int(z["count"])))
