"""Fingertip grasps (LocomoParams.fingertip): parts lower than the pads are taken with the pads'
lower part, the finger tips a set clearance above the bench; checked on a flat box whose answer
is known (every centred grasp puts the pads into the bench) and held in physics."""

import dataclasses

import numpy as np
import pytest

from jaxzms import grasping as grasp
from jaxzms.cloud import shapes
from jaxzms.sim import execution as tr
from jaxzms.sim import meshes
from jaxzms.sim import scene as scn
from jaxzms.sim.gripper_specs import ROBOTIQ_2F85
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


RING = (0.06, 0.045, 0.02)
"""A ring lying flat: outer radius, bore radius, 20 mm thick (lower than either gripper's pads).
Its 120 mm outside is beyond the 2F-85's stroke, so the grasps close across its 15 mm wall with
one finger in the bore. (The bore must be wide: a flat 22 mm pad in a bore of radius r sits
with its edges 11^2 / 2r mm into the wall, and the collision test finds a feasible pair in an
80 mm bore but none in a 60 mm one.)"""


def _ring_scene(tmp_path) -> scn.Scene:
    r_out, r_in, h = RING
    profile = np.array([(r_in, 0.0), (r_out, 0.0), (r_out, h), (r_in, h)])
    path = meshes.write_obj(tmp_path / "ring.obj", meshes.revolve(profile, 64))
    return scn.Scene("ring", (scn.PlacedObject("ring", path, (0.45, 0.0), footprint=r_out),))


def _fingers_from_axis(g, i, scene, gripper):
    """Distances of the two pads' contact lines from the part's axis (xy) for grasp i."""
    axis = np.asarray(scene.objects[0].position[:2]) - scn.BASE_IN_WORLD[:2]
    closing = g.rotation[i][:, 0]
    return sorted(float(np.linalg.norm(g.position[i][:2] + s * closing[:2] * g.width[i] / 2 - axis))
                  for s in (1, -1))


def _held(scene, g, gripper):
    fast = dataclasses.replace(tr.TrialConfig(gripper=gripper), settle_time=0.1, lift_hold=0.1,
                               final_hold=0.1)
    return tr.run_trials(scene, g.position[:1], g.rotation[:1], g.width[:1], fast)


def test_a_fingertip_grasp_holds_a_20mm_ring_between_bore_and_edge(tmp_path, rng):
    """2F-85 (85 mm stroke < the ring's 120 mm): the grasps close across the ring's wall, one
    finger in the bore, the tips clear of the bench; the best holds in C MuJoCo."""
    scene = _ring_scene(tmp_path)
    surface = scene.object_surface(20000, seed=int(rng.integers(2**31)))
    cloud = surface[surface[:, 2] > 0.002]  # no view sees the face on the bench
    cfg = dataclasses.replace(grasp.GraspConfig(), seed=int(rng.integers(2**31)), top_k=3)
    g = grasp.rank_grasps(cloud, cfg)
    assert len(g.score) >= 1
    r_out, r_in, _ = RING
    inner, outer = _fingers_from_axis(g, 0, scene, ROBOTIQ_2F85)
    assert inner < r_in + 0.003 and outer > r_out - 0.003, (inner, outer)  # across the wall
    assert abs(g.width[0] - (r_out - r_in)) < 0.006
    low = lowest_finger_point(g.position, g.rotation, g.width, cfg)
    assert np.all(low >= cfg.bench_z + cfg.tip_clearance - TIP_TOL) and np.all(g.tip_shift > 0)
    r = _held(scene, g, ROBOTIQ_2F85)
    assert r.failure.tolist() == ["none"], r.first_contact
    assert "bench" not in r.first_contact[0]


@pytest.mark.slow  # 13 s on 2 cores; the ring above is the default suite's fingertip answer
def test_a_2f140_fingertip_grasp_holds_the_gear_across_its_rim(rng):
    """2F-140: the library gear (100 mm across its teeth, 20 mm thick, no bore) closed across
    its outer rim, the tips clear of the bench; held in C MuJoCo."""
    from jaxzms.sim.gripper_specs import ROBOTIQ_2F140

    path = scn.object_dir() / "gear.obj"
    scene = scn.Scene("gear", (scn.PlacedObject("gear", path, (0.45, 0.0), footprint=0.05),))
    surface = scene.object_surface(20000, seed=int(rng.integers(2**31)))
    cloud = surface[surface[:, 2] > 0.002]
    cfg = dataclasses.replace(grasp.GraspConfig(gripper=ROBOTIQ_2F140), seed=int(rng.integers(2**31)),
                              top_k=3)
    g = grasp.rank_grasps(cloud, cfg)
    assert len(g.score) >= 1
    inner, outer = _fingers_from_axis(g, 0, scene, ROBOTIQ_2F140)
    assert inner > 0.035 and outer > 0.035, (inner, outer)  # both pads on the rim (teeth 42-50 mm out)
    assert 0.08 < g.width[0] < 0.102
    low = lowest_finger_point(g.position, g.rotation, g.width, cfg)
    assert np.all(low >= cfg.bench_z + cfg.tip_clearance - TIP_TOL)
    r = _held(scene, g, ROBOTIQ_2F140)
    assert r.failure.tolist() == ["none"], r.first_contact
