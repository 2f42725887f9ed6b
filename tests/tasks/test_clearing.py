"""Clutter clearing: the bookkeeping after a trial, and whole runs whose answers are known."""

import dataclasses
import json
import types

import numpy as np
import pytest

from jaxzms import cli
from jaxzms.grasping import planner
from jaxzms.sim import execution as tr
from jaxzms.sim import scene as scn
from jaxzms.tasks import clearing


def _objects(*names_xy):
    d = scn.object_dir()
    return tuple(scn.PlacedObject(n, d / f"{n}.obj", xy, 0.0, scn.footprint_radius(d / f"{n}.obj"))
                 for n, xy in names_xy)


def _pose(xyz):
    return [*xyz, 1.0, 0.0, 0.0, 0.0]


def test_after_trial_splits_lifted_lost_and_survivors(rng):
    objs = _objects(("soda_can", (0.4, 0.0)), ("cube", (0.6, 0.1)), ("disk", (0.5, -0.2)))
    scene = scn.Scene("three", objs)
    moved = (0.6 + rng.uniform(-0.01, 0.01), 0.1, 1.0)
    final = np.array([_pose((0.4, 0.0, 1.25)), _pose(moved), _pose((2.0, 0.0, 0.3))])
    for success in (True, False):
        res = types.SimpleNamespace(object_pose=final[None, None], target=np.array([0]),
                                    success=np.array([success]))
        lifted, lost, kept = clearing.after_trial(scene, res, min_lift=0.1)
        # The can ends 25 cm up: lifted whether or not the trial counted it held; the disk fell
        # off the bench; the cube stays where the trial left it.
        assert lifted == [0] and lost == [2]
        assert [o.name for o in kept] == ["cube"]
        np.testing.assert_allclose(kept[0].position, moved, atol=1e-12)
    res = types.SimpleNamespace(object_pose=np.array([_pose((0.4, 0.0, 1.0))] * 3)[None, None],
                                target=np.array([1]), success=np.array([False]))
    lifted, lost, kept = clearing.after_trial(scene, res, min_lift=0.1)
    assert lifted == [] and lost == [] and len(kept) == 3


def test_an_object_whose_origin_lies_below_the_bench_is_not_lost(tmp_path, rng):
    # An unseen part's OBJ need not hold its own origin: this box spans z in [30, 60] mm of
    # its frame, so resting on the bench (mesh at 1.000-1.030 m) its origin sits 3 cm below the
    # bench top. Untouched in the trial, it must stay on the bench (it was counted lost, and
    # dropped from the scene, when the origin's height was tested).
    from jaxzms.sim.meshes import write_obj

    lo, hi = np.array([-0.02, -0.02, 0.03]), np.array([0.02, 0.02, 0.06])
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    path = write_obj(tmp_path / "offset_box.obj", (corners, faces))
    xy = (0.5 + rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05))
    box = scn.PlacedObject("offset_box", path, xy, z=-0.03)
    scene = scn.Scene("offset", (box,))
    np.testing.assert_allclose(clearing.mesh_centre(box),
                               [*xy, scn.BENCH_TOP_Z + 0.015], atol=1e-9)
    res = types.SimpleNamespace(object_pose=np.array([[[[*box.position, 1.0, 0.0, 0.0, 0.0]]]]),
                                target=np.array([0]), success=np.array([False]))
    lifted, lost, kept = clearing.after_trial(scene, res, min_lift=0.1)
    assert lifted == [] and lost == [] and len(kept) == 1
    # Turned upside down about its own x axis, 20 cm up: the mesh centre rose, so it is lifted.
    up = [xy[0], xy[1], scn.BENCH_TOP_Z + 0.2, 0.0, 1.0, 0.0, 0.0]
    res = types.SimpleNamespace(object_pose=np.array([[[up]]]), target=np.array([0]),
                                success=np.array([False]))
    assert clearing.after_trial(scene, res, min_lift=0.1)[0] == [0]


def test_objects_out_of_every_view_stop_the_run_as_no_grasp(monkeypatch):
    # What the scan keeps of a cube beside the robot's base, inside the cloud's x crop that drops
    # the base: no points (as `scan_cloud` returns for it; experiment 15, pile 7: a part that
    # slipped came to rest behind the base). The run stops (no_grasp, the cube left) instead of
    # raising on the empty cloud.
    scene = scn.Scene("beside_the_base", _objects(("cube", (0.0, 0.35))))
    monkeypatch.setattr(clearing.sim_scan, "scan_cloud", lambda *a, **k: (None, np.zeros((0, 3), np.float32)))
    with pytest.warns(UserWarning, match="outside every view or the cloud.s crops"):
        run = clearing.clear_bench(scene)
    assert run.stop == "no_grasp" and [a.failure for a in run.attempts] == ["no_grasp"]
    assert [o.name for o in run.remaining.objects] == ["cube"] and run.cleared == [] and run.lost == []


@pytest.mark.slow
def test_a_cube_beside_the_base_leaves_no_cloud_points():
    from jaxzms.sim import scan as sim_scan

    scene = scn.Scene("beside_the_base", _objects(("cube", (0.0, 0.35))))
    cfg = clearing.ClearingConfig()
    assert len(sim_scan.scan_cloud(scene, cfg.cloud, cfg.zms)[1]) == 0


def test_one_object_is_cleared(tmp_path):
    out = tmp_path / "clear"
    cli.main(["clear", "--scene", "soda_can", "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["attempts"] == 1 and summary["cleared_names"] == ["soda_can"] and summary["remaining"] == 0
    assert summary["cleared_fraction"] == 1.0 and summary["attempts_per_cleared"] == 1.0
    rows = (out / "attempts.csv").read_text().splitlines()
    assert rows[0].split(",") == list(clearing.ATTEMPT_COLUMNS) and len(rows) == 2
    assert (out / "clearing.png").stat().st_size > 1000


@pytest.mark.slow
def test_frictionless_pads_stop_the_run(tmp_path):
    scene = scn.Scene("can", _objects(("soda_can", scn.SINGLE_OBJECT_XY)))
    # Pads without friction hold nothing (the can slips out in the lift, or squeezes out as
    # they close): the run ends after max_failures failed attempts, the object left.
    trial = tr.TrialConfig(physics=dataclasses.replace(tr.TrialConfig().physics, pad_friction=0.0))
    run = clearing.clear_bench(scene, clearing.ClearingConfig(max_failures=2, trial=trial))
    assert len(run.attempts) == 2 and run.cleared == [] and run.stop == "failures"
    assert all(a.failure in ("slip", "empty") for a in run.attempts)
    first, second = (np.array([a.grasp_x_m, a.grasp_y_m, a.grasp_z_m]) for a in run.attempts)
    assert np.linalg.norm(first - second) > planner.AVOID_RADIUS  # not the grasp that slipped
    assert [o.name for o in run.remaining.objects] == ["soda_can"]
    doc = clearing.write_clearing(tmp_path / "none", run, scene)
    text = (tmp_path / "none" / "summary.json").read_text()
    assert json.loads(text) == json.loads(json.dumps(doc))
    assert "NaN" not in text and json.loads(text)["attempts_per_cleared"] is None  # strict JSON


def test_a_failed_grasp_is_not_tried_again(rng):
    centres = rng.uniform(-0.1, 0.1, (5, 3))
    grasps = types.SimpleNamespace(position=centres)
    assert planner.not_avoided(grasps, np.zeros((0, 3))).all()
    near = centres[0] + 0.5 * planner.AVOID_RADIUS * np.array([1.0, 0, 0])
    assert np.flatnonzero(planner.not_avoided(grasps, np.array([near])))[0] == 1  # the best was just tried
    assert not planner.not_avoided(grasps, centres).any()


def test_bad_config_raises():
    with pytest.raises(ValueError, match="max_failures"):
        clearing.ClearingConfig(max_failures=0)
