"""The `rim` grasp type (grasping/candidates/rim.py) on a bowl standing upright: its best grasp
closes across the wall with one finger inside the bowl and one outside, as wide as the wall,
and holds the bowl in physics (C MuJoCo, lifted and shaken)."""

import dataclasses

import numpy as np

from jaxzms import grasping as grasp
from jaxzms.sim import execution as tr
from jaxzms.sim import scene as scn

RADIUS, HEIGHT, WALL = 0.08, 0.06, 0.005  # meshes.bowl's defaults


def _bowl_scene() -> scn.Scene:
    path = scn.object_dir() / "bowl.obj"
    return scn.Scene("bowl", (scn.PlacedObject("bowl", path, (0.4, 0.0), footprint=RADIUS),))


def test_the_best_rim_grasp_holds_a_bowl_with_one_finger_inside(rng):
    scene = _bowl_scene()
    bowl = scene.objects[0]
    # What views from above see of it: every surface point but the underside of the foot.
    surface = scene.object_surface(30000, seed=int(rng.integers(2**31)))
    cloud = surface[surface[:, 2] > 0.002]
    # Feasible rim grasps are rare (2-4 of ~20,000 candidates at 1024 anchors), so about one
    # anchor seed in five finds none (seen in CI-like runs, at ae4509b too): try up to five.
    for _ in range(5):
        cfg = dataclasses.replace(grasp.GraspConfig(), seed=int(rng.integers(2**31)))
        g = grasp.rank_grasps(cloud, cfg, grasp_type="rim", top_k=1)
        if len(g.score):
            break
    assert len(g.score) == 1
    centre = np.asarray(bowl.position[:2]) - scn.BASE_IN_WORLD[:2]
    closing = g.rotation[0][:, 0]
    assert abs(closing[2]) < 0.5  # closing across the wall, not through the bowl from above
    stroke = grasp.GraspConfig().gripper.stroke
    fingers = [g.position[0][:2] + s * closing[:2] * stroke / 2 for s in (1, -1)]
    r = sorted(float(np.linalg.norm(f - centre)) for f in fingers)
    inner_wall = RADIUS - WALL
    assert r[0] < inner_wall - 0.01 and r[1] > RADIUS + 0.01, r  # one inside, one outside
    assert RADIUS - 0.015 < np.linalg.norm(g.position[0][:2] - centre) < RADIUS + 0.005
    assert g.width[0] < 3 * WALL  # the wall, not the bowl
    fast = dataclasses.replace(tr.TrialConfig(), settle_time=0.1, lift_hold=0.1)
    res = tr.run_trials(scene, g.position, g.rotation, g.width, fast)
    assert res.failure.tolist() == ["none"] and res.success[0]
