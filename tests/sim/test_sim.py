"""The workcell model, its rendering and the scan pipeline, against independent references."""

import math

import jax
import mujoco
import numpy as np
import pytest
from scipy.spatial import cKDTree

from jaxzms import Intrinsics, cli, io
from jaxzms.cloud import pipeline
from jaxzms.sim import meshes, render, scan, scan_poses, scene
from oracles import ur5_dh_fk
from tolerances import (
    BENCH_SIDE_BAND_M,
    BENCH_TOP_ATOL,
    KINEMATICS_POS_ATOL,
    KINEMATICS_ROT_ATOL,
    LOOK_AT_AZIMUTH_ATOL,
    LOOK_AT_DIST_ATOL,
    LOOK_AT_MIN_COS,
    RENDER_DEPTH_MEDIAN_M,
    RENDER_NORMAL_OFFSET_M,
    ZMS_SAME_SUMS_ATOL,
)


@pytest.fixture(scope="module")
def can_scene():
    return scene.single("soda_can")


def test_kinematics_match_ur5_dh(rng, can_scene):
    m = can_scene.model()
    d = mujoco.MjData(m)
    tool = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tool0")
    base_link = np.diag([-1.0, -1.0, 1.0, 1.0])  # base_link -> DH base: pi about z
    for q in rng.uniform(-math.pi, math.pi, (20, 6)):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        ref = base_link @ ur5_dh_fk(q, scene.UR5_D, scene.UR5_A, scene.UR5_ALPHA)
        np.testing.assert_allclose(d.site_xpos[tool] - scene.BASE_IN_WORLD, ref[:3, 3],
                                   atol=KINEMATICS_POS_ATOL)
        np.testing.assert_allclose(d.site_xmat[tool].reshape(3, 3), ref[:3, :3], atol=KINEMATICS_ROT_ATOL)
    for kind, name in [(mujoco.mjtObj.mjOBJ_BODY, "base_link"), (mujoco.mjtObj.mjOBJ_BODY, "tool0"),
                       (mujoco.mjtObj.mjOBJ_BODY, "camera_depth_optical_frame"),
                       (mujoco.mjtObj.mjOBJ_CAMERA, "d435_depth")]:
        assert mujoco.mj_name2id(m, kind, name) >= 0, name


def test_camera_mount_and_optical_axes(can_scene):
    poses = render.camera_poses(can_scene.model(), scan_poses.HOME[None])
    m = can_scene.model()
    d = mujoco.MjData(m)
    d.qpos[:] = scan_poses.HOME
    mujoco.mj_kinematics(m, d)
    tool = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tool0")
    r_tool = d.site_xmat[tool].reshape(3, 3)
    # URDF rpy (0, -1.55, -1.55), then the optical frame: its z is camera_link's x.
    cy, sy, cp, sp = math.cos(-1.55), math.sin(-1.55), math.cos(-1.55), math.sin(-1.55)
    r_mount = (np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
               @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]]))
    np.testing.assert_allclose(poses[0, :3, 2], r_tool @ r_mount[:, 0], atol=KINEMATICS_POS_ATOL)
    mount = d.site_xpos[tool] - scene.BASE_IN_WORLD + r_tool @ [0, -0.07, 0.01]
    np.testing.assert_allclose(poses[0, :3, 3], mount, atol=KINEMATICS_POS_ATOL)


def _assert_same_surface(ours, ref, incidence, both, k):
    """Depths from a float32 renderer agree with C MuJoCo's float64 rays.

    MJX poses the camera in float32: ~1e-7 rad of ray direction slides a grazing hit far along
    the surface (depth error ~ 1 / cos incidence) but barely off it, so the bound is on the
    offset normal to the surface: |delta depth| / cos(axis angle) * cos(incidence).
    """
    _, axis_cos = render.unit_rays(k)
    along_ray = np.abs(ours - ref) / axis_cos.reshape(k.height, k.width)
    assert (along_ray * incidence)[both].max() < RENDER_NORMAL_OFFSET_M
    assert np.median(np.abs(ours - ref)[both]) < RENDER_DEPTH_MEDIAN_M


def test_mjx_ray_depth_matches_c_mujoco(rng, can_scene):
    m = can_scene.model()
    k = Intrinsics(50.0, 50.0, 31.5, 23.5, 64, 48)
    views = scan_poses.THESIS_VIEWS[[0, 3]] + rng.normal(0, 0.02, (2, 6))
    ours = np.asarray(jax.jit(jax.vmap(render.mjx_depth_fn(m, k)))(views))
    ref, incidence = render.depth_mujoco(m, views, k, with_incidence=True)
    assert ((ours > 0) == (ref > 0)).mean() > 0.998  # silhouette pixels may round either way
    both = (ours > 0) & (ref > 0)
    _assert_same_surface(ours, ref, incidence, both, k)


def test_depth_is_z_depth_on_the_bench(can_scene):
    m = can_scene.model()
    k = Intrinsics.d435(424, 240)
    depth, geom = render.depth_mujoco(m, scan_poses.THESIS_VIEWS, k, with_geom=True)
    poses = render.camera_poses(m, scan_poses.THESIS_VIEWS)
    bench = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "bench")
    import jaxzms
    pts, valid = jaxzms.deproject_depth(depth, k)
    base = np.asarray(jaxzms.transform_points(pts, poses))
    on_bench = (geom.reshape(6, -1) == bench) & np.asarray(valid)
    hits = base[on_bench]
    # Past the bench's edges the rays meet its vertical sides (x = -0.5, 1.5; y = +-0.5).
    band = BENCH_SIDE_BAND_M
    side = ((np.abs(hits[:, 0] + 0.5) < band) | (np.abs(hits[:, 0] - 1.5) < band)
            | (np.abs(np.abs(hits[:, 1]) - 0.5) < band))
    assert (~side).sum() > 10000
    np.testing.assert_allclose(hits[~side][:, 2], 0.0, atol=BENCH_TOP_ATOL)  # the bench top is z = 0


def test_clutter_is_reproducible_and_non_overlapping():
    a, b, c = scene.clutter(15, 7), scene.clutter(15, 7), scene.clutter(15, 8)
    assert a == b and a != c and len(a.objects) == 15
    (x0, x1), (y0, y1) = scene.CLUTTER_REGION
    for i, o in enumerate(a.objects):
        assert x0 <= o.xy[0] - o.footprint and o.xy[0] + o.footprint <= x1
        assert y0 <= o.xy[1] - o.footprint and o.xy[1] + o.footprint <= y1
        for p in a.objects[i + 1:]:
            assert math.dist(o.xy, p.xy) > o.footprint + p.footprint
    a.model()  # compiles


def _coverage(cloud, truth, tol):
    d, _ = cKDTree(cloud).query(truth)
    return (d <= tol).mean()


def test_soda_can_scan_geometry(can_scene):
    cfg = pipeline.CloudConfig()
    views = scan.render_views([can_scene], cfg)
    assert (views.object_pixels >= scan.MIN_OBJECT_PIXELS).all(), "every thesis view sees the can"
    out, _ = pipeline.run_scan_clouds(views.depth, views.poses, 0.001, 0.008, cfg)
    pts = out.points[0][: int(out.count[0])]
    truth = can_scene.object_surface(200_000, seed=1)
    dist, _ = cKDTree(truth).query(pts)
    assert dist.max() <= 0.001 / 2 + 0.001  # no bench, robot or stray points
    assert pts[:, 2].min() >= 0.002
    r = np.hypot(truth[:, 0] - 0.4, truth[:, 1])
    side = (r > 0.032) & (truth[:, 2] > 0.005) & (truth[:, 2] < 0.117)
    top = truth[:, 2] > 0.1219
    assert _coverage(pts, truth[side], 0.0015) >= 0.9
    assert _coverage(pts, truth[top], 0.0015) >= 0.9
    # The ZMS that came with the cloud is the kernel's exact ZMS of that cloud.
    ref = __import__("jaxzms").zms(pts, 0.008)
    np.testing.assert_allclose(out.zms.shift[0][: len(pts)], ref.shift, atol=ZMS_SAME_SUMS_ATOL)


def test_unseen_mesh_by_object_flag(rng, tmp_path):
    """A user mesh in an arbitrary (unstable) orientation is dropped, settles, and is scanned
    in its resting pose: the cloud lies on the mesh in the pose summary.json records, which
    rests on the bench."""
    import json

    import trimesh

    # A torus-knot-ish shape the project has never seen: a random rotated box plus a sphere.
    parts = [trimesh.creation.box(rng.uniform(0.03, 0.07, 3)),
             trimesh.creation.icosphere(3, rng.uniform(0.02, 0.035))]
    parts[1].apply_translation([0, 0, 0.04])
    mesh = trimesh.util.concatenate(parts)
    mesh.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
    mesh.export(tmp_path / "unseen.stl")
    cli.main(["scan", "--object", str(tmp_path / "unseen.stl"), "--resolution", "424x240",
              "--voxel-size", "0.002", "--out", str(tmp_path / "out")])
    pts = io.read_pcd(tmp_path / "out" / "cloud.pcd")
    placed = scene.user_object(tmp_path / "unseen.stl", workdir=tmp_path)
    pose = json.loads((tmp_path / "out" / "summary.json").read_text())["objects"][0]
    rest = scene.PlacedObject.from_json(pose, placed)
    truth = rest.world_vertices(meshes.sample_surface(meshes.load_mesh(placed), 200_000))
    truth = truth - scene.BASE_IN_WORLD
    # At rest on the bench top, to within the physics shape's inset: each convex part collides
    # as a hull of `ObjectPhysics.max_hull_vertices` (32) vertices, and the true surface of a
    # 35 mm sphere lies up to 4.5 mm outside its 32-vertex hull (2.6 mm at 20 mm; MuJoCo's
    # hull graph, `experiments/hull_gap.py`'s measure on icospheres), so the mesh may dip that far
    # into the bench (3.6 mm seen), plus the contact's ~0.1 mm.
    assert abs(truth[:, 2].min()) < 0.006
    dist, _ = cKDTree(truth).query(pts)
    assert len(pts) > 200 and dist.max() <= 0.002 / 2 + 0.001
    visible = truth[truth[:, 2] > truth[:, 2].max() - 0.01]  # the top is seen by every view
    assert _coverage(pts, visible, 0.0025) >= 0.9


def test_bad_object_files(tmp_path):
    with pytest.raises(SystemExit, match="no such mesh file"):
        cli.main(["scan", "--object", str(tmp_path / "nope.stl")])
    (tmp_path / "x.step").write_text("x")
    with pytest.raises(SystemExit, match="must be .obj, .stl or .ply"):
        cli.main(["scan", "--object", str(tmp_path / "x.step")])
    meshes.write_obj(tmp_path / "big.obj", meshes.cube(50.0))  # millimetres by mistake
    with pytest.raises(SystemExit, match="millimetres"):
        cli.main(["scan", "--object", str(tmp_path / "big.obj")])


@pytest.mark.slow
def test_batched_worlds_equal_single_runs_and_noise_is_seeded():
    cfg = pipeline.CloudConfig(intrinsics=Intrinsics.d435(424, 240))
    scenes = [scene.single("cube"), scene.single("bowl")]
    views = scan.render_views(scenes, cfg)
    both, caps = pipeline.run_scan_clouds(views.depth, views.poses, 0.003, 0.012, cfg)
    for w in range(2):
        one, _ = pipeline.run_scan_clouds(views.depth[w:w + 1], views.poses[w:w + 1], 0.003, 0.012, cfg,
                                          max_points=caps.capacities.max_points,
                                          cell_capacity=caps.capacities.cell_capacity)
        assert int(one.count[0]) == int(both.count[w])
        np.testing.assert_array_equal(one.points[0], both.points[w])
    noisy = pipeline.CloudConfig(intrinsics=cfg.intrinsics, noise_px=0.08)
    a, _ = pipeline.run_scan_clouds(views.depth[:1], views.poses[:1], 0.003, 0.012, noisy, seed=3)
    b, _ = pipeline.run_scan_clouds(views.depth[:1], views.poses[:1], 0.003, 0.012, noisy, seed=3)
    np.testing.assert_array_equal(a.points, b.points)
    assert not np.array_equal(a.points, both.points[:1])
    far = pipeline.CloudConfig(intrinsics=cfg.intrinsics, depth_min=0.5)
    c, _ = pipeline.run_scan_clouds(views.depth[:1], views.poses[:1], 0.003, 0.012, far)
    assert int(c.view_counts[0, 0].sum()) < int(both.view_counts[0, 0].sum())  # the 0.5 m blind zone


def test_look_at_views_aim_at_the_target(can_scene):
    m = can_scene.model()
    target = np.array([0.4, 0.0, 0.05])
    q = scan_poses.look_at_views(m, target)
    poses = render.camera_poses(m, q)
    to_target = target - poses[:, :3, 3]
    dist = np.linalg.norm(to_target, axis=1)
    np.testing.assert_allclose(dist, 0.4, atol=LOOK_AT_DIST_ATOL)
    cos = np.sum(poses[:, :3, 2] * to_target, axis=1) / dist
    assert (cos > LOOK_AT_MIN_COS).all()  # the optical axis points at the target
    az = np.degrees(np.arctan2(-to_target[:, 1], -to_target[:, 0]))
    np.testing.assert_allclose(np.diff(np.unwrap(np.radians(az))), np.radians(60), atol=LOOK_AT_AZIMUTH_ATOL)
    _, geom = render.depth_mujoco(m, q, Intrinsics.d435(424, 240), with_geom=True)
    assert (np.isin(geom, np.flatnonzero(m.geom_group == 2)).sum(axis=(1, 2)) > 1000).all()


def test_scan_cli_multi_world_outputs(tmp_path):
    import json

    cli.main(["scan", "--scene", "clutter", "--layout", "grid", "--worlds", "2", "--resolution", "424x240",
              "--voxel-size", "0.004", "--radius", "0.012", "--out", str(tmp_path)])
    for w in range(2):
        d = tmp_path / f"world_{w:03d}"
        summary = json.loads((d / "summary.json").read_text())
        assert summary["scene"] == f"clutter15_seed{w}" and len(summary["objects"]) == 15
        stages = summary["points_after_stage"]
        assert (stages["depth"] >= stages["z_crop"] >= stages["view_voxel"] == stages["assembled"]
                >= stages["x_crop"] >= stages["voxel"])
        assert len(summary["per_view"]) == 6 and summary["timings_s"]["compile"] >= 0
        cloud = io.read_pcd(d / "cloud.pcd")
        assert len(cloud) == stages["voxel"] == len(io.read_zms_array(d / "zms_array.txt"))


@pytest.mark.slow  # ~30 s of Warp kernel compiles on a CPU: the GPU renderer's own tier
@pytest.mark.skipif(not render.warp_available(),
                    reason="warp-lang not installed (pip install 'jaxzms[warp]')")
def test_warp_renderer_matches_c_mujoco(rng, can_scene):
    cfg = pipeline.CloudConfig(intrinsics=Intrinsics.d435(424, 240))
    q = scan_poses.THESIS_VIEWS + rng.normal(0, 0.02, (6, 6))
    ours = render.depth_warp(can_scene.model(), q, cfg.intrinsics)
    ref, incidence = render.depth_mujoco(can_scene.model(), q, cfg.intrinsics, with_incidence=True)
    assert ((ours > 0) == (ref > 0)).mean() > 0.998
    both = (ours > 0) & (ref > 0)
    # MJX poses the camera in float32: ~1e-7 rad of ray direction, which slides a grazing hit far
    # along the surface (depth error ~ 1 / cos incidence) but barely off it. Bound the offset
    # normal to the surface, |delta depth| / cos(axis angle) * cos(incidence), on every pixel.
    _assert_same_surface(ours, ref, incidence, both, cfg.intrinsics)
    with pytest.raises(ValueError, match="centred principal point"):
        render.depth_warp(can_scene.model(), q, Intrinsics(100.0, 100.0, 10.0, 20.0, 64, 48))


def test_stereo_shadow_agrees_with_rays_cast_from_the_right_imager():
    """The sensor's stereo shadow, computed from the left depth image alone, against C MuJoCo
    rays cast from the right imager (x = +50 mm in the optical frame) to each pixel's surface
    point of a clutter scene: a pixel is truly shadowed when the ray meets a geom more than 2 mm
    before the point. The image test samples surfaces at pixel centres, so it misses up to about
    a pixel at each shadow's edge and surfaces turning away from the right imager between
    samples; it must not invent shadows."""
    from jaxzms import deproject_depth, transform_points
    from jaxzms.sim import scene_registry, sensor

    sc = scene_registry.named_scene("clutter", layout="grid")
    m, d = sc.model(), mujoco.MjData(sc.model())
    k = Intrinsics.d435(424, 240)
    ours_total = truth_total = 0
    for q in scan_poses.THESIS_VIEWS[[0, 5]]:
        depth = render.depth_mujoco(m, q[None], k)[0]
        pose = render.camera_poses(m, q[None])[0]
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        pts, valid = deproject_depth(depth, k)
        pts = np.asarray(transform_points(pts, pose)) + scene.BASE_IN_WORLD
        right = pose[:3, 3] + scene.BASE_IN_WORLD + 0.05 * pose[:3, 0]
        vec = pts - right
        reach = np.linalg.norm(vec, axis=1)
        geom, dist = np.zeros(len(vec), np.int32), np.zeros(len(vec))
        mujoco.mj_multiRay(m, d, right, np.ascontiguousarray((vec / reach[:, None]).reshape(-1)),
                           np.array(scene.SCENE_GROUPS, np.uint8), 1, -1, geom, dist, None, len(vec), 20.0)
        truth = np.asarray(valid) & (geom >= 0) & (dist < reach - 0.002)
        ours = np.asarray(sensor.stereo_shadow(depth, k.fx, 0.05)[0]).reshape(-1)
        assert (ours & ~truth).sum() <= 0.02 * ours.sum()
        ours_total, truth_total = ours_total + ours.sum(), truth_total + truth.sum()
        assert (ours == truth)[np.asarray(valid)].mean() > 0.99
    assert 0.7 * truth_total <= ours_total <= truth_total


def test_scan_folder_with_the_d435_sensor(rng, tmp_path, can_scene):
    """`jobs.scan_folder` through the D435 model: summary.json records the sensor and its
    parameters, results.npz the reported and the true poses (a small rigid error apart), and the
    depth has the sensor's invalid pixels; the ideal sensor returns the views it was given."""
    import json

    from jaxzms.sim.sensor import SensorConfig
    from jaxzms.tasks import jobs

    d435 = SensorConfig.d435()
    seed = int(rng.integers(2**31))
    params, cfg = pipeline.ZmsConfig(0.004, 0.012), pipeline.CloudConfig()
    views, cloud, _, _ = jobs.scan_folder([can_scene], tmp_path / "scan", params=params, config=cfg,
                                          resolution="424x240", renderer="mujoco", seed=seed, sensor=d435)
    summary = json.loads((tmp_path / "scan" / "summary.json").read_text())
    recorded = summary["parameters"]["sensor"]
    assert recorded == d435.to_json() and recorded["name"] == "d435" and recorded["dropout"] == 0.01
    npz = np.load(tmp_path / "scan" / "results.npz")
    error = np.linalg.inv(npz["true_camera_poses"].astype(np.float64)) @ npz["camera_poses"]
    angle = np.arccos(np.clip((np.trace(error[:, :3, :3], axis1=1, axis2=2) - 1) / 2, -1, 1))
    assert (np.linalg.norm(error[:, :3, 3], axis=1) < 8 * d435.pose_sigma).all()
    assert (angle < 8 * d435.pose_sigma_rad).all() and (angle > 0).all()
    ideal = render.depth_mujoco(can_scene.model(), views.qpos[0], Intrinsics.d435(424, 240))
    assert ((npz["depth"] == 0) & (ideal > 0)).sum() > 0.01 * (ideal > 0).sum()  # shadow, band, dropout
    assert int(cloud.count[0]) > 0
    plain = scan.ScanViews(views.depth, views.poses, views.qpos, views.object_pixels, 0.0)
    assert scan.sense_views(plain, cfg, SensorConfig.ideal()) is plain
    with pytest.raises(ValueError, match="add noise twice"):
        scan.sense_views(plain, pipeline.CloudConfig(noise_px=0.08), d435)


def test_auto_fusion_fuses_a_noisy_part_inside_the_box_and_nothing_else():
    """`scan.fusion_for`: "auto" becomes the TSDF for a noisy sensor (or noise_px): over the
    object place's box where every object lies in it, over the clutter workspace's where that
    holds them, and past every box with the views' own points kept outside it (a warning);
    exact depth keeps the views' union; an explicit choice is kept."""
    from jaxzms.sim.sensor import SensorConfig

    d = scene.object_dir()
    part = scene.Scene("one", (scene.PlacedObject("cube", d / "cube.obj", (0.4, 0.0), footprint=0.04),))
    wide = scene.Scene("two", (*part.objects, scene.PlacedObject("cube", d / "cube.obj", (0.7, 0.3),
                                                                  footprint=0.04)))
    auto = pipeline.CloudConfig()
    assert scan.inside_fusion_box([part], auto.tsdf) and not scan.inside_fusion_box([wide], auto.tsdf)
    assert scan.fusion_for([part], auto, SensorConfig.d435()).fusion == "tsdf"
    assert not scan.fusion_for([part], auto, SensorConfig.ideal()).fuses
    assert scan.fusion_for([part], pipeline.CloudConfig(noise_px=0.08), SensorConfig.ideal()).fuses
    with pytest.warns(UserWarning, match="unfused"):  # past every box: the views' own points there
        past = scan.fusion_for([wide], auto, SensorConfig.d435())
    assert past.fusion == "tsdf" and past.tsdf.outside == "views"
    assert past.tsdf.box_lower == pipeline.WORKSPACE_BOX[0]
    asked = pipeline.CloudConfig(fusion="none")
    assert scan.fusion_for([part], asked, SensorConfig.d435()) is asked
    # a pile in the clutter workspace: fused over the workspace's box, unless the user set a box
    pile = scene.Scene("pile", tuple(scene.PlacedObject("cube", d / "cube.obj", xy, footprint=0.04)
                                     for xy in [(0.5, -0.08), (0.62, 0.1), (0.55, 0.0)]))
    fused = scan.fusion_for([pile], auto, SensorConfig.d435())
    assert fused.fusion == "tsdf" and fused.tsdf.box_lower == pipeline.WORKSPACE_BOX[0]
    assert scan.inside_fusion_box([pile], fused.tsdf)
    assert fused.tsdf.grid().shape[0] > auto.tsdf.grid().shape[0]
    mine = pipeline.CloudConfig(tsdf=pipeline.TsdfConfig(box_lower=(0.3, -0.1, -0.01),
                                                         box_upper=(0.5, 0.1, 0.1)))
    with pytest.warns(UserWarning, match="unfused"):
        kept = scan.fusion_for([pile], mine, SensorConfig.d435())
    assert kept.tsdf.box_lower == mine.tsdf.box_lower and kept.tsdf.outside == "views"
    assert fused.tsdf.outside == "drop"
    assert not scan.fusion_for([pile], auto, SensorConfig.ideal()).fuses
