"""Settled clutter and the pool of worlds, against independent checks: C MuJoCo's collision
detection at the settled poses, a re-run of the physics from rest, the trials' own physics,
and C MuJoCo rays of each world's own model."""

import dataclasses
import json
import math
from collections import deque

import mujoco
import numpy as np
import pytest
from scipy.spatial import cKDTree

from jaxzms import Intrinsics, cli, io
from jaxzms.sim import drops, layouts, meshes, render, scan_poses, scene, settle_mjx, trial_world, worlds
from jaxzms.sim import pool as sim_pool
from jaxzms.sim.scene_registry import scene_of_scan
from tolerances import (
    FLOAT64_ATOL,
    MJX_SETTLE_ANGLE_DEG,
    MJX_SETTLE_POS_M,
    REST_SPEED_M_S,
    SCAN_TO_TRIAL_DRIFT_M,
    SETTLE_PENETRATION_M,
)

SMALL = Intrinsics(50.0, 50.0, 31.5, 23.5, 64, 48)
"""A coarse camera (64 x 48, ~65 degrees) for depth comparisons that need no detail."""


def _seed(rng) -> int:
    return int(rng.integers(2**31))


def _supported_from_the_bench(model, data, n: int) -> set[int]:
    """Object indices connected to the bench (world body 0) through contacts."""
    edges: dict[int, set[int]] = {}
    for c in data.contact[: data.ncon]:
        a, b = (int(model.geom_bodyid[g]) for g in c.geom)
        edges.setdefault(a, set()).add(b)
        edges.setdefault(b, set()).add(a)
    seen, todo = {0}, deque([0])
    while todo:
        for nxt in edges.get(todo.popleft(), ()):
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return {b - 1 for b in seen if 1 <= b <= n}


def test_a_settled_world_rests_on_the_bench_without_interpenetration(rng):
    n = 4
    sc = worlds.drop_clutter(n, _seed(rng))
    model = worlds.settle_model(sc.objects)  # its objects at the settled poses, at rest
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    depth = -data.contact.dist[: data.ncon].min()
    assert depth <= SETTLE_PENETRATION_M
    assert sc.settle.max_penetration_m == pytest.approx(max(depth, 0.0), abs=1e-12)
    assert _supported_from_the_bench(model, data, n) == set(range(n)), "an object floats"
    assert sc.settle.objects_on_bench == n and sc.settle.max_speed_m_s < REST_SPEED_M_S
    # At rest: the physics, run on from those poses at zero velocity, moves nothing.
    radius = worlds.reach(sc.objects)
    fastest = 0.0
    for _ in range(round(0.2 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        fastest = max(fastest, worlds.object_speeds(data.qvel, radius).max())
    assert fastest < REST_SPEED_M_S
    # And in the grasp trials' physics (box bench, no damping, no no-slip) it stays put.
    tm = trial_world.objects_spec(sc, trial_world.TrialConfig())[0].compile()
    td = mujoco.MjData(tm)
    start = td.qpos.reshape(-1, 7)[:, :3].copy()
    mujoco.mj_step(tm, td, nstep=round(trial_world.TrialConfig().settle_time / tm.opt.timestep))
    assert np.linalg.norm(td.qpos.reshape(-1, 7)[:, :3] - start, axis=1).max() < SCAN_TO_TRIAL_DRIFT_M


def test_a_seed_gives_the_same_world_twice(rng):
    seed = _seed(rng)
    a, b = worlds.drop_clutter(3, seed), worlds.drop_clutter(3, seed)
    assert a == b  # poses and settle stats, bit for bit
    c = worlds.drop_clutter(3, seed + 1)
    assert c != a
    assert worlds.drop_clutters(3, [seed, seed + 1], threads=2) == [a, c]  # threads change nothing
    assert [o.name for o in a.objects] == drops.composition(3, seed, sorted(drops.library_files()))


def test_drops_start_clear_of_each_other_over_the_region(rng):
    files = drops.library_files()
    names = drops.composition(8, _seed(rng), sorted(files))
    config = worlds.SettleConfig()
    drop = drops.drop_poses(names, files, rng, config)
    model = worlds.settle_model(drop)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert data.ncon == 0, "a drop starts touching the bench or another object"
    (x0, x1), (y0, y1) = scene.CLUTTER_REGION
    for o in drop:
        v = o.world_vertices(meshes.mesh_vertices(o.mesh_file))
        assert v[:, 0].min() >= x0 and v[:, 0].max() <= x1 and v[:, 1].min() >= y0 and v[:, 1].max() <= y1
        assert v[:, 2].min() >= scene.BENCH_TOP_Z + config.drop_gap - 1e-9
        assert abs(np.linalg.norm(o.orientation) - 1) < 1e-12


def test_an_object_wider_than_the_region_in_some_turns_is_turned_again(rng, tmp_path):
    # An 11 x 12 x 13 cm box in a 20 cm square: its bounding circle fits about 21 % of random
    # turns and not the others. Every drop must place it inside the region (it used to raise
    # whenever the first turn did not fit), and one that fits in no turn still raises. (The
    # 12 x 13 x 14 cm box this test used fits 3.6 % of turns: `ORIENTATION_TRIES` = 100 missed
    # them all in 2.6 % of drops, so the test failed in about one run of eight.)
    from jaxzms.sim.layouts import PILE_BOX

    box = meshes.write_obj(tmp_path / "big.obj", meshes.box((0.11, 0.12, 0.13)))
    (x0, x1), (y0, y1) = PILE_BOX
    for _ in range(5):
        drop = drops.drop_poses(["big"], {"big": box}, np.random.default_rng(_seed(rng)), region=PILE_BOX)
        v = drop[0].world_vertices(meshes.mesh_vertices(box))
        assert v[:, 0].min() >= x0 - 1e-9 and v[:, 0].max() <= x1 + 1e-9
        assert v[:, 1].min() >= y0 - 1e-9 and v[:, 1].max() <= y1 + 1e-9
    huge = meshes.write_obj(tmp_path / "huge.obj", meshes.box((0.2, 0.2, 0.2)))
    with pytest.raises(ValueError, match="does not fit the clutter region"):
        drops.drop_poses(["huge"], {"huge": huge}, np.random.default_rng(0), region=PILE_BOX)


def test_a_pile_of_a_plate_wider_than_its_box_in_every_turn_gets_a_wider_box(tmp_path):
    from jaxzms.sim import layouts

    plate = meshes.write_obj(tmp_path / "plate.obj", meshes.box((0.21, 0.21, 0.02)))
    with pytest.warns(UserWarning, match="box is widened"):
        sc = layouts.pile_scene({"plate": plate}, seed=3)
    assert sc.settle.objects_on_bench == 1 and sc.settle.max_speed_m_s < worlds.SettleConfig().rest_speed
    v = sc.objects[0].world_vertices(meshes.mesh_vertices(plate))
    assert v[:, 2].min() > scene.BENCH_TOP_Z - 0.002 and v[:, 2].max() < scene.BENCH_TOP_Z + 0.05  # flat


def test_a_drop_that_leaves_the_region_or_does_not_rest_is_resampled():
    cube = drops.library_files(["cube"])["cube"]
    over_the_edge = scene.PlacedObject("cube", cube, (scene.CLUTTER_REGION[0][1] + 0.2, 0.0), z=0.05,
                                       quat=(0.9, 0.3, 0.2, 0.1))
    res = worlds.settle_mujoco((over_the_edge,))
    assert not res.settled
    hurried = worlds.SettleConfig(max_time=0.1, check_dt=0.05, rest_time=0.05, max_attempts=2)
    with pytest.raises(ValueError, match="no drop came to rest in 2 attempts"):
        worlds.drop_clutter(3, 0, config=hurried)


def test_rest_is_a_whole_window_of_slow_steps():
    config = worlds.SettleConfig(check_dt=0.05, rest_time=0.1, min_time=0.2)
    times = np.arange(1, 11) * 0.05
    speeds = np.array([1, 1, 1e-4, 1e-4, 1e-4, 1e-4, 1, 1e-4, 1e-4, 1e-4])
    # Checks 2-5 are slow, but a window must start at min_time (0.2 s): the first window of two
    # slow checks that does (checks 4 and 5, 0.2-0.3 s) ends at check 5.
    assert worlds.rest_index(speeds, times, config) == 5
    assert worlds.rest_index(np.ones(10), times, config) is None
    assert worlds.window_speed(speeds, 5, config) == pytest.approx(1e-4)


def test_depth_of_world_k_in_the_pool_equals_its_own_model(rng):
    seeds = [_seed(rng) for _ in range(3)]
    scenes = [worlds.drop_clutter(4, seeds[0]), worlds.drop_clutter(3, seeds[1]), scene.clutter(5, seeds[2]),
              scene.single("mug"), scene.Scene("empty", ())]
    pool = sim_pool.pool_model(scenes)
    assert len(pool.slots) > max(len(s.objects) for s in scenes)  # every world parks some copies
    arm = scan_poses.THESIS_VIEWS[[0, 2, 4]] + rng.normal(0, 0.02, (3, 6))
    depth = sim_pool.render_pool(pool, scenes, arm, SMALL)
    for w, sc in enumerate(scenes):
        ref, geom = render.depth_mujoco(sc.model(), arm, SMALL, with_geom=True)
        np.testing.assert_array_equal(depth[w], ref)  # the same float64 rays, the same hits
        if sc.objects:
            assert np.isin(geom, np.flatnonzero(sc.model().geom_group == 2)).sum() > 50
    with pytest.raises(ValueError, match="copies"):
        sim_pool.world_qpos(sim_pool.pool_model(scenes[3:4]), scene.clutter(3, 1, names=["mug"]))


@pytest.mark.slow  # ~30 s of Warp kernel compiles on a CPU: the GPU renderer's own tier
@pytest.mark.skipif(not render.warp_available(),
                    reason="warp-lang not installed (pip install 'jaxzms[warp]')")
def test_one_warp_call_renders_every_world_of_the_pool(rng):
    scenes = [worlds.drop_clutter(3, _seed(rng)), scene.clutter(4, _seed(rng))]
    pool = sim_pool.pool_model(scenes)
    k = Intrinsics.d435(424, 240)
    arm = scan_poses.THESIS_VIEWS[:2]
    ours = sim_pool.render_pool(pool, scenes, arm, k, renderer="warp")
    for w, sc in enumerate(scenes):
        ref = render.depth_mujoco(sc.model(), arm, k)
        both = (ours[w] > 0) & (ref > 0)
        assert ((ours[w] > 0) == (ref > 0)).mean() > 0.998
        assert np.median(np.abs(ours[w] - ref)[both]) < 1e-6


def test_scan_cli_drops_clutter_and_records_how_it_settled(tmp_path):
    out = tmp_path / "scan"
    cli.main(["scan", "--scene", "clutter", "--clutter-objects", "3", "--seed", "5",
              "--resolution", "424x240", "--voxel-size", "0.004", "--radius", "0.012", "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    want = worlds.drop_clutter(3, 5)
    assert summary["scene"] == want.name and summary["parameters"]["layout"] == "drop"
    settle = summary["settle"]
    assert settle["max_penetration_m"] <= SETTLE_PENETRATION_M and settle["max_speed_m_s"] < REST_SPEED_M_S
    assert settle["objects_on_bench"] == 3 and settle == want.settle.to_json()
    # The trials rebuild the settled scene (6-DoF poses) from the summary: what is scanned is grasped.
    rebuilt = scene_of_scan(summary)
    for a, b in zip(rebuilt.objects, want.objects):
        np.testing.assert_array_equal(a.position, b.position)
        np.testing.assert_allclose(a.orientation, b.orientation, atol=FLOAT64_ATOL)  # renormalised
    cloud = io.read_pcd(out / "cloud.pcd")
    dist, _ = cKDTree(rebuilt.object_surface(100_000)).query(cloud)
    assert len(cloud) > 300 and np.percentile(dist, 99) <= 0.004 / 2 + 0.001  # the cloud is those objects


def test_placed_objects_keep_the_upright_pose_and_take_any_other():
    path = drops.library_files(["cube"])["cube"]
    upright = scene.PlacedObject("cube", path, (0.5, 0.1), yaw=0.3)
    np.testing.assert_allclose(upright.orientation, [math.cos(0.15), 0, 0, math.sin(0.15)])
    np.testing.assert_allclose(upright.position, [0.5, 0.1, scene.BENCH_TOP_Z])
    tilted = dataclasses.replace(upright, z=0.02, quat=(1.0, 1.0, 0.0, 0.0))  # 90 degrees about x
    np.testing.assert_allclose(tilted.world_vertices([[0, 0, 0.05]]), [[0.5, 0.05, 1.02]], atol=1e-12)
    again = scene.PlacedObject.from_json(json.loads(json.dumps(tilted.to_json())), path)
    np.testing.assert_array_equal(again.position, tilted.position)
    np.testing.assert_allclose(again.orientation, tilted.orientation, atol=FLOAT64_ATOL)
    with pytest.raises(ValueError, match="quat"):
        scene.PlacedObject("cube", path, (0.5, 0.1), quat=(0.0, 0.0, 0.0, 0.0))
    d = mujoco.MjData(m := scene.Scene("t", (tilted,)).model())
    mujoco.mj_kinematics(m, d)
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object_0")
    np.testing.assert_allclose(d.xquat[body], tilted.orientation, atol=1e-15)


@pytest.mark.slow
def test_mjx_settles_simple_drops_as_c_mujoco_does():
    cube = drops.library_files(["cube"])["cube"]
    tilt = math.radians(25)
    tilted = (math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0)
    batch = [(scene.PlacedObject("cube", cube, (0.5, 0.0), z=0.02),),
             (scene.PlacedObject("cube", cube, (0.6, 0.1), z=0.04, quat=tilted),)]
    config = worlds.SettleConfig(max_time=2.0)
    ours = settle_mjx.settle_mjx(batch, config, impl="jax")
    for drop, res in zip(batch, ours):
        ref = worlds.settle_mujoco(drop, config)
        assert res.settled and ref.settled
        assert res.stats.max_penetration_m <= SETTLE_PENETRATION_M
        assert res.stats.max_speed_m_s < REST_SPEED_M_S
        np.testing.assert_allclose(res.objects[0].position, ref.objects[0].position, atol=MJX_SETTLE_POS_M)
        cos = abs(float(np.dot(res.objects[0].orientation, ref.objects[0].orientation)))
        assert math.degrees(2 * math.acos(min(1.0, cos))) < MJX_SETTLE_ANGLE_DEG


@pytest.mark.parametrize("layout", ["pile", "packed"])
def test_benchmark_layouts_are_deterministic_per_seed_and_at_rest(layout):
    """VGN / GIGA's layouts of the user's meshes: the same seed gives the same world, every
    object rests on the bench (slower than the rest speed), none lost."""
    folder = scene.object_dir()
    files = {k: folder / f"{k}.obj" for k in ("cube", "soda_can", "mug")}
    a = layouts.benchmark_scene(layout, files, 4)
    b = layouts.benchmark_scene(layout, files, 4)
    assert [o.to_json() for o in a.objects] == [o.to_json() for o in b.objects]
    assert a.settle.objects_on_bench == 3 and a.settle.max_speed_m_s < worlds.SettleConfig().rest_speed
    if layout == "packed":  # each stands in its own resting pose: the library's upright ones
        assert all(abs(o.rotation[2, 2]) > 0.99 for o in a.objects)
    assert a.name.startswith(layout)
