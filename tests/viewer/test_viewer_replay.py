"""The trial replay of the viewer (`jaxzms view OUT` on a `jaxzms trial` folder), headless: a tiny
real trial (a box held, a grasp beside it), written by `jaxzms.tasks.trials.write_trials`, drawn where
trajectories.npz says, in the colours trials.csv says."""

import csv
import dataclasses
import json
import socket
import time
import types

import numpy as np
import pytest
import trimesh

from jaxzms.cli import clouds as cli_clouds
from jaxzms.sim import execution as tr
from jaxzms.sim import gripper_physics as gm
from jaxzms.sim import meshes
from jaxzms.sim import scene as scn
from jaxzms.sim.gripper_specs import ROBOTIQ_2F85
from jaxzms.tasks import trials
from jaxzms.viewer import app as viewer
from jaxzms.viewer import replay

POSE_ATOL = 2e-5
"""Drawn vs recorded world vertices, m (trajectories.npz stores float32 poses)."""
BOX = (0.05, 0.12, 0.05)
DOWN_X = np.column_stack([[1, 0, 0], [0, -1, 0], [0, 0, -1]]).astype(float)
FAST = tr.TrialConfig(
    settle_time=0.1, approach_speed=0.4, squeeze_time=0.15, lift_speed=0.4, lift_hold=0.1,
    shake_amplitude=0.03, final_hold=0.1, physics=dataclasses.replace(gm.GripperPhysics(), close_speed=0.3))
"""tests/sim/test_execution.py's fast protocol (2.4 s)."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _quat_matrix(q) -> np.ndarray:
    """(w, x, y, z) -> 3x3 rotation, written out (independent of MuJoCo and viser)."""
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _world(pose7, local) -> np.ndarray:
    return np.asarray(local, float) @ _quat_matrix(pose7[3:]).T + np.asarray(pose7[:3], float)


def _drawn(handle) -> np.ndarray:
    """A viser mesh handle's vertices in the world."""
    return _world(np.concatenate([handle.position, handle.wxyz]), handle.vertices)


def _same_points(a, b, atol):
    """Every point of a has one of b within atol and back (MuJoCo may reorder mesh vertices)."""
    d = np.linalg.norm(a[:, None] - b[None], axis=2)
    ab, ba = d.min(axis=1).max(), d.min(axis=0).max()
    assert ab < atol and ba < atol, (ab, ba)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("replay")
    box = meshes.write_obj(tmp / "box.obj", meshes.box(BOX))
    scene = scn.Scene("box", (scn.PlacedObject("box", box, (0.4, 0.0)),))
    centre = [0.4, 0.0, BOX[2] / 2 + 0.005]
    beside = [0.4, BOX[1] / 2 + ROBOTIQ_2F85.pad_width / 2 + 0.03, centre[2]]
    res = tr.run_trials(scene, [centre, beside], [DOWN_X, DOWN_X], None, FAST, backend="mujoco")
    assert list(res.failure) == ["none", "empty"]
    trials.write_trials(tmp / "out", res, config=FAST, scene=scene)
    return tmp / "out"


@pytest.fixture(scope="module")
def app(folder):
    a = viewer.ReplayApp(replay.load_replay(folder), port=_free_port())
    yield a
    a.stop()


def _show(app, t, s):
    app.gui_trial.value = app.labels[t]
    app.gui_sample.value = s
    assert (app.trial, app.sample) == (t, s)


def test_trial_folder_is_recognised_and_loaded(folder, tmp_path):
    assert replay.is_trial_folder(folder) and not replay.is_trial_folder(tmp_path)
    rep = replay.load_replay(folder)
    with np.load(folder / "trajectories.npz") as z:
        assert rep.gripper_pose.shape == z["gripper_pose"].shape and rep.object_pose.shape[2] == 1
    with open(folder / "trials.csv", newline="") as f:
        assert [r["failure"] for r in csv.DictReader(f)] == [r["failure"] for r in rep.rows]
    assert rep.gripper is ROBOTIQ_2F85  # the preset, by summary.json's gripper name
    params = json.loads((folder / "summary.json").read_text())["parameters"]
    assert params["gripper"]["name"] == rep.gripper.name


def test_meshes_sit_at_the_recorded_poses(app, folder):
    """At several trials and samples: the box's drawn vertices are the mesh file's moved by the
    recorded object pose; the palm's are its box moved by the recorded gripper pose."""
    with np.load(folder / "trajectories.npz") as z:
        gpose, opose = z["gripper_pose"], z["object_pose"]
    file_verts = np.asarray(trimesh.load(folder.parent / "box.obj", force="mesh").vertices, float)
    g = ROBOTIQ_2F85
    half = np.asarray(g.palm_size) / 2
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    corners[:, 2] -= g.finger_length + half[2]  # the palm sits behind the fingers (gripper_model)
    n = gpose.shape[1]
    for t, s in [(0, 0), (0, n // 2), (0, n - 1), (1, n // 3), (1, n - 1)]:
        _show(app, t, s)
        _same_points(_drawn(app.handles["object_0"]), _world(opose[t, s, 0], file_verts), POSE_ATOL)
        _same_points(_drawn(app.handles["palm"]), _world(gpose[t, s], corners), POSE_ATOL)
    _show(app, 0, n - 1)
    lifted = _drawn(app.handles["object_0"])[:, 2].min()
    assert lifted > scn.BASE_IN_WORLD[2] + 0.5 * FAST.lift_height  # the held box is up in the air


def test_colours_follow_trials_csv_and_the_controls_change_the_drawing(app, folder):
    with open(folder / "trials.csv", newline="") as f:
        success = [int(r["success"]) for r in csv.DictReader(f)]
    assert success == [1, 0]
    n = len(app.replay.time)
    for t in (0, 1, 0):
        _show(app, t, n - 1)
        want = replay.SUCCESS_RGB if success[t] else replay.FAILURE_RGB
        assert tuple(app.handles["palm"].color) == want and tuple(app.handles["finger_1_shank"].color) == want
        assert ("success" if success[t] else "failure: empty") in app.gui_status.content
    _show(app, 0, 0)
    start = np.array(app.handles["palm"].position)
    _show(app, 0, n - 1)
    assert np.linalg.norm(np.array(app.handles["palm"].position) - start) > 0.05  # moved
    _show(app, 1, n - 1)
    v = app.version
    app.gui_play.value = True
    try:
        t0 = time.time()
        while app.version < v + 3 and time.time() - t0 < 5:
            time.sleep(0.05)
    finally:
        app.gui_play.value = False
    assert app.version >= v + 3 and app.sample != n - 1  # play wraps round and advances


def test_fingers_open_then_close_to_the_measured_opening(app):
    rep, g = app.replay, ROBOTIQ_2F85
    close = rep.phases["close"][0]
    assert rep.opening(0, 0) == pytest.approx(g.stroke)
    assert rep.opening(0, close - 1) == pytest.approx(g.stroke)
    assert rep.opening(0, len(rep.time) - 1) == pytest.approx(float(rep.rows[0]["opening_m"]))
    _show(app, 0, len(rep.time) - 1)
    pads = [_drawn(app.handles[f"finger_{k}_pad"]) for k in (1, 2)]
    centres = [p.mean(axis=0) for p in pads]
    gap = np.linalg.norm(centres[1] - centres[0]) - g.finger_thickness
    assert gap == pytest.approx(float(rep.rows[0]["opening_m"]), abs=1e-4)


def test_cli_view_routes_a_trial_folder_to_the_replay(folder, monkeypatch, capsys):
    def stop(_):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli_clouds, "time", types.SimpleNamespace(sleep=stop))
    cli_clouds.view(folder, port=_free_port())
    got = capsys.readouterr()
    assert "(2 trials; Ctrl-C to stop)" in got.out + got.err


def test_geom_meshes_of_primitives_span_their_sizes():
    """Boxes, spheres, capsules and cylinders become meshes of their extents, at their poses;
    planes are left out."""
    import mujoco

    xml = """<mujoco><worldbody><geom name="floor" type="plane" size="1 1 0.1"/>
      <body name="b" pos="0.1 0.2 0.3" quat="0.7071068 0 0 0.7071068"><freejoint/>
        <geom name="box" type="box" size="0.01 0.02 0.03" pos="0 0.05 0"/>
        <geom name="ball" type="sphere" size="0.02"/>
        <geom name="pill" type="capsule" size="0.01 0.04"/>
        <geom name="can" type="cylinder" size="0.03 0.05"/></body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    got = {m.name: m for m in replay.geom_meshes(model, model.qpos0)}
    assert set(got) == {"box", "ball", "pill", "can"}
    ext = {k: np.ptp(m.vertices, axis=0) for k, m in got.items()}
    np.testing.assert_allclose(ext["box"], [0.02, 0.04, 0.06], atol=1e-9)
    np.testing.assert_allclose(ext["ball"], [0.04] * 3, atol=1e-3)
    np.testing.assert_allclose(ext["pill"][2], 2 * 0.04 + 2 * 0.01, atol=1e-6)
    np.testing.assert_allclose(ext["can"][[0, 2]], [0.06, 0.10], atol=1e-3)
    # the box's centre: body (0.1, 0.2, 0.3) turned 90 deg about z, offset 5 cm along body y
    np.testing.assert_allclose(got["box"].position, [0.05, 0.2, 0.3], atol=1e-6)
    np.testing.assert_allclose(_quat_matrix(got["box"].wxyz), [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-6)
