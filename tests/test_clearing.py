"""Clutter clearing: the bookkeeping after a trial, and whole runs whose answers are known."""

import dataclasses
import json
import types

import numpy as np
import pytest

from jaxzms import clearing, cli
from jaxzms.sim import execution as tr
from jaxzms.sim import scene as scn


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
    assert np.linalg.norm(first - second) > clearing.AVOID_RADIUS  # not the grasp that slipped
    assert [o.name for o in run.remaining.objects] == ["soda_can"]
    doc = clearing.write_clearing(tmp_path / "none", run, scene)
    text = (tmp_path / "none" / "summary.json").read_text()
    assert json.loads(text) == json.loads(json.dumps(doc))
    assert "NaN" not in text and json.loads(text)["attempts_per_cleared"] is None  # strict JSON


def test_a_failed_grasp_is_not_tried_again(rng):
    centres = rng.uniform(-0.1, 0.1, (5, 3))
    grasps = types.SimpleNamespace(position=centres)
    assert clearing.best_untried(grasps, np.zeros((0, 3))) == 0
    near = centres[0] + 0.5 * clearing.AVOID_RADIUS * np.array([1.0, 0, 0])
    assert clearing.best_untried(grasps, np.array([near])) == 1  # the best one was just tried
    assert clearing.best_untried(grasps, centres) is None


def test_bad_config_raises():
    with pytest.raises(ValueError, match="max_failures"):
        clearing.ClearingConfig(max_failures=0)
