"""Fingertip grasps (LocomoParams.fingertip): parts lower than the pads are taken with the pads'
lower part, the finger tips a set clearance above the bench; checked on a flat box whose answer
is known (every centred grasp puts the pads into the bench) and held in physics."""

import dataclasses

import numpy as np
import pytest

from jaxzms import grasp, shapes
from jaxzms.gripper import ROBOTIQ_2F85
from jaxzms.sim import execution as tr
from jaxzms.sim import meshes
from jaxzms.sim import scene as scn
from oracles import lowest_finger_point

FLAT = (0.05, 0.12, 0.02)
"""A flat bar lying on the bench: 20 mm tall, lower than the 2F-85's 38 mm pads."""
TIP_TOL = 2e-4
"""A fingertip grasp's lowest finger point vs bench + tip_clearance, m (float32 frames)."""


def _flat_cloud(rng) -> np.ndarray:
    pts = shapes.box(6000, FLAT, center=(0.4, 0.0, FLAT[2] / 2), seed=rng)
    return pts[pts[:, 2] > 1e-4]  # no view sees the face on the bench


def test_a_part_lower_than_the_pads_gets_fingertip_grasps_clear_of_the_bench(rng):
    cloud = _flat_cloud(rng)
    plain = grasp.rank_grasps(cloud, dataclasses.replace(grasp.GraspConfig(), fingertip=False, top_k=5))
    assert plain.feasible == 0 and plain.rejected["bench"] > 0  # the known answer without them
    cfg = dataclasses.replace(grasp.GraspConfig(), top_k=5)
    g = grasp.rank_grasps(cloud, cfg)
    assert len(g.score) == 5
    assert np.all(g.tip_shift > 0)
    low = lowest_finger_point(g.position, g.rotation, g.width, cfg)
    assert np.all(low >= cfg.bench_z + cfg.tip_clearance - TIP_TOL)
    # The contacts (the pair's midpoint) stay on the pads, at least tip_contact above the tips.
    assert np.all(g.tip_shift <= ROBOTIQ_2F85.pad_height / 2 - cfg.tip_contact + 1e-6)
    assert np.all(np.abs(g.width - FLAT[0]) < 0.006)  # across the 5 cm side, the one that fits


@pytest.fixture(scope="module")
def flat_scene(tmp_path_factory):
    path = meshes.write_obj(tmp_path_factory.mktemp("flat") / "flat.obj", meshes.box(FLAT))
    return scn.Scene("flat", (scn.PlacedObject("flat", path, (0.4, 0.0)),))


def test_a_fingertip_grasp_holds_the_flat_bar_with_the_tips_off_the_bench(flat_scene):
    """Top-down across the 5 cm side, drawn back so the tips keep 3 mm from the bench: held
    after the lift and the shake, and nothing of the gripper touched the bench."""
    cfg = grasp.GraspConfig()
    shift = ROBOTIQ_2F85.pad_height / 2 - (FLAT[2] / 2 - cfg.tip_clearance)
    centre = np.array([[0.4, 0.0, FLAT[2] / 2 + shift]])
    down_x = np.column_stack([[1, 0, 0], [0, -1, 0], [0, 0, -1]]).astype(float)[None]
    fast = dataclasses.replace(tr.TrialConfig(), settle_time=0.1, lift_hold=0.1, final_hold=0.1)
    r = tr.run_trials(flat_scene, centre, down_x, None, fast)
    assert r.failure.tolist() == ["none"]
    assert not r.approach_contact[0] and r.clean[0]
    assert "bench" not in r.first_contact[0]
