"""Push to the edge (grasping/push.py, sim/pushing.py) and the edge grasp type
(grasping/candidates/edge.py): plans against a brute-force reading of synthetic clouds, and the
known answer in physics: a disk that nothing grasps lying flat is pushed until it overhangs
the bench's edge, and the edge grasp then holds it."""

import math

import numpy as np
import pytest

from jaxzms.grasping import push
from jaxzms.grasping.candidates import edge
from jaxzms.grasping.config import GraspConfig
from jaxzms.grasping.planner import PlannerConfig
from jaxzms.grasping.protocol import SensedScene
from jaxzms.kernels.locomo import Reject
from jaxzms.sim import scene as scn
from jaxzms.tasks import clearing

CFG = GraspConfig()
G = CFG.gripper
EPS = 1e-6  # m: float32 spacing at the bench (~6e-8 m at 0.5 m) with room for the kernel's sums


def _disk_top(rng, centre_xy, radius, height, n=3000):
    """Points on a flat disk's top face (what views from above see of a disk on the bench)."""
    r = radius * np.sqrt(rng.uniform(0, 1, n))
    t = rng.uniform(0, 2 * math.pi, n)
    return np.column_stack([centre_xy[0] + r * np.cos(t), centre_xy[1] + r * np.sin(t), np.full(n, height)])


def _box(rng, centre, size, n=1500):
    return np.asarray(centre) + rng.uniform(-0.5, 0.5, (n, 3)) * np.asarray(size)


def test_clusters_split_separated_parts(rng):
    a = _box(rng, (0.5, 0.0, 0.02), (0.04, 0.04, 0.04))
    b = _box(rng, (0.5, 0.1, 0.02), (0.04, 0.04, 0.04))
    stray = _box(rng, (0.2, -0.3, 0.05), (0.001, 0.001, 0.001), n=5)
    label = push.clusters(np.vstack([a, b, stray]))
    la, lb, ls = label[: len(a)], label[len(a): len(a) + len(b)], label[len(a) + len(b):]
    assert len(set(la)) == 1 and len(set(lb)) == 1 and la[0] != lb[0] and la[0] >= 0
    assert (ls == -1).all()  # fewer than MIN_POINTS: noise


def test_a_disk_is_pushed_straight_to_the_nearer_edge(rng):
    radius, height = rng.uniform(0.07, 0.11), rng.uniform(0.008, 0.017)  # the edge grasp spans 17.7 mm
    side = int(rng.choice([-1, 1]))
    c = np.array([rng.uniform(0.45, 0.6), side * rng.uniform(0.02, 0.15)])
    cloud = _disk_top(rng, c, radius, height)
    plan = push.plan_push(cloud, CFG, arm=False)
    assert plan is not None and plan.edge == side and not plan.closed
    np.testing.assert_allclose(plan.direction, [0, side, 0], atol=1e-12)
    # Brute force: the outermost point must travel to the edge plus the overhang, after the
    # START_GAP the fingers travel before they meet the disk.
    centroid = cloud.mean(0)
    front = (side * (cloud[:, 1] - centroid[1])).max()
    overhang = min(push.OVERHANG, front - push.KEEP_ON)
    edge_y = CFG.bench_y[1] if side > 0 else CFG.bench_y[0]
    travel = side * (edge_y - centroid[1]) - front + overhang
    assert math.isclose(plan.overhang, overhang, abs_tol=1e-9)
    assert math.isclose(plan.distance, travel + push.START_GAP, abs_tol=1e-9)
    # The fingers come down behind the disk: the fork's fingers (inner faces stroke/2 either
    # side of the line) clear every point by START_GAP.
    lat = np.abs(cloud[:, 0] - plan.start[0])
    band = (lat >= G.stroke / 2) & (lat <= G.stroke / 2 + G.finger_thickness)
    finger_front = side * plan.start[1] + G.pad_width / 2
    assert math.isclose((side * cloud[band, 1]).min() - finger_front, push.START_GAP, abs_tol=1e-9)
    assert math.isclose(plan.start[2], push.TIP_HEIGHT + G.pad_height / 2)
    r = plan.rotation
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) > 0 and r[2, 2] == -1.0  # approach straight down


def test_a_part_in_the_way_turns_the_push(rng):
    c = np.array([0.55, 0.1])
    disk = _disk_top(rng, c, 0.1, 0.01)
    free = push.plan_push(disk, CFG, arm=False)
    assert free.edge == 1 and free.direction[1] == 1.0
    block = _box(rng, (0.55, 0.33, 0.03), (0.04, 0.04, 0.06))  # in the straight corridor to +y
    plan = push.plan_push(np.vstack([disk, block]), CFG, arm=False)
    assert plan is not None and not np.allclose(plan.direction, free.direction)
    assert plan.cluster[: len(disk)].all() and not plan.cluster[len(disk):].any()


def test_parts_too_tall_or_too_low_are_not_pushed(rng):
    tall = _box(rng, (0.5, 0.1, 0.05), (0.25, 0.25, 0.1))  # taller than the stroke can span
    low = _disk_top(rng, (0.5, 0.1), 0.1, 0.004)  # lower than the fingers can push
    assert push.plan_push(tall, CFG, arm=False) is None
    assert push.plan_push(low, CFG, arm=False) is None
    assert push.plan_push(np.zeros((0, 3)), CFG, arm=False) is None


def _scene(cloud):
    n = len(cloud)
    return SensedScene(cloud.astype(np.float32), np.ones(n, bool), np.zeros((n, 3)), np.zeros((n, 3)))


def test_edge_candidates_close_across_an_overhang(rng):
    overhang, thick = rng.uniform(0.025, 0.04), rng.uniform(0.008, 0.017)
    side = int(rng.choice([-1, 1]))
    radius = 0.1
    c = (rng.uniform(0.45, 0.6), side * (0.5 + overhang - radius))
    cloud = _disk_top(rng, c, radius, thick, n=6000)
    cand = edge.generate(_scene(cloud), CFG)
    ok = np.flatnonzero(cand.valid)
    assert len(ok)
    edge_y = 0.5 * side
    tilt = push.EDGE_TILT
    for i in ok:
        p, r = cand.centre[i], cand.rotation[i]
        offset = side * (p[1] - edge_y)
        # Brute force in float64: the points in the window, from the tips' gap outside the edge
        # to a pad height past the centre, and their top (the part's thickness). The kernel
        # decides in float32, so a point within EPS of the window's edge may fall either way:
        # the count lies between the window shrunk and grown by EPS.
        rel = side * (cloud[:, 1] - edge_y)

        def window(eps, x=p[0], rel=rel, offset=offset):
            return (np.abs(cloud[:, 0] - x) <= G.pad_width / 2 + eps) & (rel >= edge.EDGE_GAP - eps) & (
                rel <= offset + G.pad_height / 2 + eps)

        inner, outer = window(-EPS), window(EPS)
        top = cloud[outer, 2].max()
        assert cloud[inner, 2].max() - 1e-6 <= 2 * p[2] <= top + 1e-6
        assert inner.sum() <= cand.contacts[i, 0] <= outer.sum()
        assert outer.sum() - inner.sum() <= 2  # the tolerance admits a point or two, not a row
        # The opening where the tilted pads meet the part: the upper pad's inner face reaches the
        # top at its tip, the lower one's the underside at its outer end (the boxes' corners).
        up, low = (r @ np.array([k * cand.width[i] / 2, 0.0, k * G.pad_height / 2]) + p for k in (1, -1))
        assert math.isclose(up[2], top, abs_tol=1e-5) and math.isclose(low[2], 0.0, abs_tol=1e-5)
        np.testing.assert_allclose(r[:, 0], [0, -side * math.sin(tilt), math.cos(tilt)], atol=1e-12)
        np.testing.assert_allclose(r[:, 2], [0, -side * math.cos(tilt), -math.sin(tilt)], atol=1e-12)
        assert np.linalg.det(r) > 0 and edge.clears_bench(p, r, CFG, side, cand.width[i])
        # The centre is the least offset: a millimetre further in than the tips' gap allows
        # over the bench test's clearance, and a finger is in the bench.
        inward = p - [0, side * (edge.EDGE_GAP - CFG.clearance + 0.001), 0]
        assert offset == pytest.approx(edge.EDGE_GAP) or not edge.clears_bench(inward, r, CFG, side,
                                                                                cand.width[i])
    best = ok[np.argmax(cand.score[ok])]
    assert abs(cand.centre[best, 0] - cloud[:, 0].mean()) < G.pad_width  # across from the centroid


def test_the_edge_grasps_centre_keeps_the_lower_finger_outside_the_edge():
    """`edge_offset` against the boxes' corners, brute force: at the offset every box corner
    below the bench top (plus clearance) lies at least EDGE_GAP outside the edge, open and
    closed, and 1 mm further in one does (where the offset is not the floor EDGE_GAP)."""
    from jaxzms.grasping.files import gripper_boxes

    signs = np.array(np.meshgrid(*[[-0.5, 0.5]] * 3, indexing="ij")).reshape(3, -1).T
    for thick in (0.004, 0.01, 0.017):
        for side in (1, -1):
            r = push.edge_frame(side)
            off = push.edge_offset(side, thick, CFG)
            gaps = []
            for shift in (0.0, 0.001):
                centre = np.array([0.0, side * (0.5 + off - shift), thick / 2])
                worst = np.inf
                for opening in (G.stroke, push.edge_opening(thick, CFG)):
                    for c, size in gripper_boxes(G, opening):
                        corners = (c + signs * size) @ r.T + centre
                        low = corners[:, 2] < CFG.clearance
                        if low.any():
                            worst = min(worst, (side * (corners[low, 1] - side * 0.5)).min())
                gaps.append(worst)
            assert gaps[0] >= edge.EDGE_GAP - 1e-12
            assert off == edge.EDGE_GAP or gaps[1] < edge.EDGE_GAP


def test_no_edge_grasp_on_a_short_or_uneven_overhang(rng):
    short = _disk_top(rng, (0.5, 0.5 + 0.008 - 0.1), 0.1, 0.01)  # 8 mm out: under the tips' gap + bite
    assert not edge.generate(_scene(short), CFG).valid.any()
    ramp = _disk_top(rng, (0.5, 0.5 + 0.05 - 0.1), 0.1, 0.01)
    ramp[:, 2] += np.maximum(ramp[:, 1] - 0.5, 0)  # bent up 45 degrees past the edge: not flat
    assert not edge.generate(_scene(ramp), CFG).valid.any()


def test_a_noisy_flat_overhang_is_grasped_and_a_stepped_one_is_not(rng):
    """Raw D435 points at the side edge scatter ~1.2 mm about a plate's top: the window's full
    range (over 4 mm) would call it uneven, its 90th-10th percentile spread does not, and the
    thickness read from the 90th percentile stays within 2 sigma of the plate's. A plate with a
    5 mm step along the edge, a third of the window on each level, is refused."""
    thick, sigma = rng.uniform(0.009, 0.012), 0.0012
    c = (rng.uniform(0.2, 0.3), 0.5 + 0.04 - 0.1)
    noisy = _disk_top(rng, c, 0.1, thick, n=8000)
    noisy[:, 2] += rng.normal(0, sigma, len(noisy))
    over = noisy[noisy[:, 1] > 0.5 + edge.EDGE_GAP]
    assert np.ptp(over[:, 2]) > edge.FLAT_TOLERANCE  # the old test's measure
    cand = edge.generate(_scene(noisy), CFG)
    ok = np.flatnonzero(cand.valid)
    assert len(ok)
    assert np.all(np.abs(2 * cand.centre[ok, 2] - thick) < 2 * sigma)  # centre halfway up
    stepped = _disk_top(rng, c, 0.1, thick, n=8000)
    stepped[:, 2] += np.where(np.sin(stepped[:, 0] * 2 * np.pi / 0.02) > 0.3, 0.005, 0.0)  # ridges
    assert not edge.generate(_scene(stepped), CFG).valid.any()


def test_views_see_where_a_pixel_returned_depth_and_nowhere_else(rng):
    """`sensing.views_see` against a pinhole by hand: one camera 0.6 m over the bench looking
    down (tilted a little), its depth 0 in a left band of random width. Points projecting into
    the band, outside the image, behind the camera or past the far limit are seen by no view;
    the rest by one; a second, identical view counts them twice."""
    from jaxzms.grasping.sensing import views_see
    from jaxzms.kernels.camera import Intrinsics
    from oracles import look_at

    k = Intrinsics(fx=300.0, fy=300.0, cx=79.5, cy=59.5, width=160, height=120)
    pose = look_at(np.array([0.4 + rng.uniform(-0.05, 0.05), 0.0, 0.6]), np.array([0.4, 0.02, 0.0]))
    band = int(rng.integers(5, 40))
    depth = np.full((k.height, k.width), 0.6, np.float32)
    depth[:, :band] = 0.0
    pts = rng.uniform([0.1, -0.3, -0.1], [0.7, 0.3, 0.7], (4000, 3))
    cam = (pts - pose[:3, 3]) @ pose[:3, :3]
    u = np.round(k.fx * cam[:, 0] / cam[:, 2] + k.cx)
    v = np.round(k.fy * cam[:, 1] / cam[:, 2] + k.cy)
    want = (cam[:, 2] >= 0.2) & (cam[:, 2] <= 0.65) & (u >= band) & (u < k.width) & (v >= 0) & (v < k.height)
    got = views_see(pts, depth[None], pose[None], k, depth_min=0.2, depth_max=0.65)
    assert 100 < want.sum() < len(pts) - 100  # both kinds drawn
    np.testing.assert_array_equal(got, want.astype(int))
    np.testing.assert_array_equal(views_see(pts, np.stack([depth, depth]), np.stack([pose, pose]), k,
                                            depth_min=0.2, depth_max=0.65), 2 * want)


def test_a_push_goes_where_the_views_would_see_its_overhang(rng):
    """`plan_push(seen=)`: with views blind past the +y edge the disk goes to the -y edge, with
    both blind there is no push, and a `seen` that sees everything changes nothing."""
    disk = _disk_top(rng, (0.5, rng.uniform(0.02, 0.08)), 0.1, 0.01)  # nearer +y: pushed there
    free = push.plan_push(disk, CFG, arm=False)
    assert free.edge == 1
    every = push.plan_push(disk, CFG, arm=False, seen=lambda p: np.ones(len(p), bool))
    np.testing.assert_allclose(every.direction, free.direction)
    left = push.plan_push(disk, CFG, arm=False, seen=lambda p: p[:, 1] < 0.5)
    assert left is not None and left.edge == -1
    assert push.plan_push(disk, CFG, arm=False, seen=lambda p: np.abs(p[:, 1]) < 0.5) is None


def test_height_noise_reads_a_planes_noise_and_not_its_ridges(rng):
    """`edge.height_noise`: a flat window's Gaussian height noise within 15 %, a noise-free
    ridged window's (5 mm steps every centimetre, ~1 mm point spacing) under a fifth of a mm."""
    sigma = rng.uniform(0.0005, 0.003)
    xy = rng.uniform(0, 0.03, (900, 2))
    flat = np.column_stack([xy, 0.01 + rng.normal(0, sigma, len(xy))])
    assert edge.height_noise(flat) == pytest.approx(sigma, rel=0.15)
    ridged = np.column_stack([xy, 0.01 + 0.005 * (np.floor(xy[:, 0] / 0.01) % 2)])
    assert edge.height_noise(ridged) < 0.0002 and edge.spread(ridged[:, 2]) > edge.FLAT_TOLERANCE


def test_the_bench_test_refuses_tips_inside_the_edge():
    r = push.edge_frame(1)
    width = push.edge_opening(0.01, CFG)
    outside = push.edge_grasp_centre(0.5, 1, 0.01, CFG)
    assert edge.clears_bench(outside, r, CFG, 1, width)
    assert not edge.clears_bench(outside - [0, 0.01, 0], r, CFG, 1, width)  # lower finger into the bench
    assert edge.clears_bench(outside + [0, 0, 0.2], r, CFG, 1, width)  # all above the bench top


def test_own_shadow_is_under_the_part_only():
    part = np.array([[0.5, 0.52, 0.01], [0.51, 0.52, 0.01]])
    vox = np.array([[0.5, 0.52, 0.004], [0.5, 0.52, 0.03], [0.6, 0.52, 0.004]])
    np.testing.assert_array_equal(edge.own_shadow(vox, part, 0.004), [True, False, False])


def test_a_push_is_an_attempt_but_not_a_grasp_attempt():
    d = scn.object_dir()
    scene = scn.Scene("one", (scn.PlacedObject("disk", d / "disk.obj", (0.5, 0.0), footprint=0.1),))
    row = dict(objects_before=1, score=math.nan, lost="", objects_after=1, scan_s=1.0, rank_s=1.0,
               trial_s=1.0, settle_s=0.0)
    attempts = [clearing.PickAttempt(0, success=False, failure=clearing.PUSH, target="disk", cleared="",
                                     type=clearing.PUSH, **row),
                clearing.PickAttempt(1, success=True, failure="none", target="disk", cleared="disk",
                                     type="edge", **row)]
    run = clearing.Clearing(attempts, ["disk"], [], scn.Scene("one", ()), "emptied")
    s = clearing.summarize_clearing(run, scene)
    assert s["attempts"] == 2 and s["grasp_attempts"] == 1 and s["pushes"] == 1
    assert s["success_rate"] == 1.0 and s["failures"] == {} and s["attempts_per_cleared"] == 2.0


def test_a_pushed_disk_overhangs_the_edge_and_is_then_held(rng):
    from jaxzms.grasping.ranking import rank_grasps
    from jaxzms.grasping.sensing import unknown_space
    from jaxzms.sim import drops, pushing
    from jaxzms.sim import execution as tr
    from jaxzms.sim import scan as sim_scan
    from jaxzms.sim.meshes import mesh_vertices

    path = scn.object_dir() / "disk.obj"  # 200 mm x 10 mm: wider than the stroke, too thin to pinch
    xy = (rng.uniform(0.45, 0.6), rng.uniform(-0.1, 0.1))
    disk = scn.PlacedObject("disk", path, xy, yaw=rng.uniform(0, 2 * math.pi), footprint=0.1)
    cc = clearing.ClearingConfig()
    _, cloud = sim_scan.scan_cloud(scn.Scene("disk", (disk,)), cc.cloud, cc.zms)
    plan = push.plan_push(np.asarray(cloud), cc.grasps, arm=False)
    assert plan is not None
    res = pushing.run_push(scn.Scene("disk", (disk,)), plan, cc.trial, cc.pushing)
    moved = drops.settled_object(disk, res.object_pose[0])
    v = moved.world_vertices(mesh_vertices(path))
    past = (plan.edge * v[:, 1]).max() - 0.5  # how far the disk overhangs the edge
    assert plan.overhang - 0.015 < past < plan.overhang + 0.01, (past, plan.overhang)
    assert clearing.on_bench(clearing.mesh_centre(moved)) and abs(v[:, 2].min() - 1.0) < 0.002  # flat
    scene = scn.Scene("disk", (moved,))
    views, cloud = sim_scan.scan_cloud(scene, cc.cloud, cc.zms)
    c = cc.cloud
    unknown = unknown_space(cloud, views.depth[0], views.poses[0], c.intrinsics, cc.grasps,
                            depth_min=c.depth_min, depth_max=c.depth_max)
    g = rank_grasps(np.asarray(cloud), cc.grasps, grasp_type="edge", obstacles=unknown, top_k=1)
    assert len(g.score) == 1 and math.isclose(g.width[0], push.edge_opening(0.01, CFG), abs_tol=0.003)
    trial = tr.run_trials(scene, g.position, g.rotation, g.width, cc.trial)
    assert trial.failure.tolist() == ["none"], trial.first_contact


def test_a_neighbour_in_the_pushed_parts_path_refuses_that_push(rng):
    disk = _disk_top(rng, (0.55, 0.1), 0.1, 0.01)
    assert np.allclose(push.plan_push(disk, CFG, arm=False).direction, [0, 1, 0])
    # Beside the gripper's corridor (8 cm off the push line, the fingers and palm reach 6.5 and
    # 7.5 cm) but in the disk's own path: a straight push would shove it to the edge.
    block = _box(rng, (0.63, 0.33, 0.015), (0.03, 0.03, 0.03))
    cloud = np.vstack([disk, block])
    plan = push.plan_push(cloud, CFG, arm=False)
    assert plan is not None
    # Brute force: the disk's points swept along the plan stay clear of the block.
    path = np.linspace(0, plan.distance, 60)
    swept = (disk[None, :, :2] + path[:, None, None] * plan.direction[:2]).reshape(-1, 2)
    from scipy.spatial import cKDTree
    assert cKDTree(swept).query(block[:, :2])[0].min() > 0.005


def test_a_speck_of_noise_in_the_path_does_not_refuse_a_push_and_a_part_there_does(rng):
    """A D435 scan leaves isolated points on the bench (clusters of fewer than `MIN_POINTS`):
    one in the straight push's path leaves the plan unchanged; as many points as a small part
    (`MIN_POINTS`, within `LINK`) there turn it."""
    disk = _disk_top(rng, (0.55, 0.1), 0.1, 0.01)
    alone = push.plan_push(disk, CFG, arm=False)
    at = np.array([0.55 + rng.uniform(-0.01, 0.01), rng.uniform(0.3, 0.36), rng.uniform(0.004, 0.02)])
    specks = at + rng.uniform(-0.05, 0.05, (3, 3)) * [1, 1, 0]  # 3 points, each its own cluster
    assert (push.clusters(np.vstack([disk, specks]))[len(disk):] == -1).all()
    noisy = push.plan_push(np.vstack([disk, specks]), CFG, arm=False)
    np.testing.assert_allclose(noisy.direction, alone.direction)
    assert noisy.distance == pytest.approx(alone.distance)
    part = _box(rng, at, (0.004, 0.004, 0.004), n=push.MIN_POINTS)
    turned = push.plan_push(np.vstack([disk, part]), CFG, arm=False)
    assert turned is None or not np.allclose(turned.direction, alone.direction)


def test_plan_push_drops_non_finite_rows_and_refuses_bad_shapes(rng):
    disk = _disk_top(rng, (0.55, 0.1), 0.1, 0.01)
    with_nan = np.vstack([disk, [[np.nan, 0.0, 0.0]]])
    a, b = push.plan_push(disk, CFG, arm=False), push.plan_push(with_nan, CFG, arm=False)
    assert b is not None and np.allclose(a.start, b.start) and a.distance == b.distance
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        push.plan_push(disk[:, :2], CFG, arm=False)


def test_unknown_space_under_another_sensed_part_refuses_an_edge_grasp(rng):
    cloud = _disk_top(rng, (0.5, 0.5 + 0.05 - 0.1), 0.1, 0.01, n=6000)
    # Another part hanging over the palm's place (beyond the pads' window, above the palm, whose
    # top is 0.148 m up): the space under it is unseen, and the workcell's free space beside the
    # bench ends there.
    shelf = _box(rng, (0.5, 0.61, 0.19), (0.2, 0.1, 0.004), n=3000)
    both = np.vstack([cloud, shelf])
    free = edge.generate(_scene(both), CFG)
    assert free.valid.any()  # the cloud test passes: the shelf is above the palm
    g = np.mgrid[0.40:0.60:0.004, 0.502:0.66:0.004, 0.002:0.186:0.004].reshape(3, -1).T
    under_disk = g[(g[:, 2] < 0.01) & (np.hypot(g[:, 0] - 0.5, g[:, 1] - 0.45) < 0.1)]
    assert edge.generate(_scene(both)._replace(unknown=under_disk), CFG).valid.sum() == free.valid.sum()
    blocked = edge.generate(_scene(both)._replace(unknown=g), CFG)  # unseen space under the shelf
    assert not blocked.valid.any()
    assert (blocked.reason[free.valid] == int(Reject.UNKNOWN_SPACE)).all()


def test_pushes_are_not_failures_and_stop_after_max_pushes(monkeypatch):
    d = scn.object_dir()
    scene = scn.Scene("one", (scn.PlacedObject("disk", d / "disk.obj", (0.5, 0.0), footprint=0.1),))
    calls = []

    def fake(outcomes):
        def attempt(sc, index, config, avoid=(), allow_push=False):
            calls.append(allow_push)
            failure = outcomes[min(index, len(outcomes) - 1)]
            if failure == clearing.PUSH and not allow_push:
                failure = "no_grasp"
            row = clearing.PickAttempt(index, 1, False, failure, "disk", math.nan, "", "", 1, 0.0, 0.0, 0.0,
                                       0.0, type=failure if failure == clearing.PUSH else "")
            return row, sc, [], [], np.zeros(3)
        return attempt

    cfg = clearing.ClearingConfig(max_failures=2)
    monkeypatch.setattr(clearing, "attempt_once", fake([clearing.PUSH] * 5))
    run = clearing.clear_bench(scene, cfg)
    assert [a.failure for a in run.attempts] == [clearing.PUSH, clearing.PUSH, "no_grasp"]
    assert calls == [True, True, False] and run.stop == "no_grasp"
    calls.clear()
    outcomes = [clearing.PUSH, "slip", clearing.PUSH, "drop", "drop"]
    monkeypatch.setattr(clearing, "attempt_once", fake(outcomes))
    run = clearing.clear_bench(scene, cfg)  # a push between two failed grasps does not reset the streak
    assert [a.failure for a in run.attempts] == [clearing.PUSH, "slip", clearing.PUSH, "drop"]
    assert run.stop == "failures"
    calls.clear()
    no_edge = clearing.ClearingConfig(max_failures=2, planner=PlannerConfig(types=("antipodal", "pinch")))
    monkeypatch.setattr(clearing, "attempt_once", fake([clearing.PUSH]))
    assert clearing.clear_bench(scene, no_edge).stop == "no_grasp" and calls == [False]


def test_the_arm_takes_the_pitched_edge_grasp_not_a_horizontal_one(rng):
    """The arm test's finding (issue 37) and its fix: along the bench's side edge a horizontal
    edge grasp is never executable by the cell's UR5 (its pre-grasp 10 cm out is past reach),
    the approach pitched EDGE_TILT down is for |x| <= 0.3 m (and not at 0.45 m), and with it
    `plan_push` plans the disk's push with the arm test on, ending where the arm takes it."""
    from jaxzms.sim import kinematics
    from jaxzms.sim.trial_world import TrialConfig

    xs = np.linspace(-0.3, 0.3, 7)
    for side in (1, -1):
        centres = np.stack([push.edge_grasp_centre(x, side, 0.01, CFG) for x in [*xs, 0.45]])
        flat = kinematics.grasp_motion(centres, np.broadcast_to(push.edge_frame(side, 0.0), (8, 3, 3)),
                                       TrialConfig())
        assert not flat.ok.any() and set(flat.reason) == {"reach"}
        pitched = kinematics.grasp_motion(centres, np.broadcast_to(push.edge_frame(side), (8, 3, 3)),
                                          TrialConfig())
        assert pitched.ok[:7].all() and not pitched.ok[7]
    disk = _disk_top(rng, (rng.uniform(0.15, 0.3), 0.1), 0.1, 0.01)
    plan = push.plan_push(disk, CFG)
    assert plan is not None
    end = plan.start + plan.distance * plan.direction
    way = np.stack([plan.start + [0, 0, push.PUSH_LIFT], plan.start, end, end + [0, 0, push.PUSH_LIFT]])
    assert kinematics.motion(way[None], plan.rotation[None]).ok[0]
    x_end = (disk.mean(0) + (plan.distance - push.START_GAP) * plan.direction)[0]
    grasp = push.edge_grasp_centre(x_end, plan.edge, 0.01, CFG)
    assert kinematics.grasp_motion(grasp[None], push.edge_frame(plan.edge)[None], TrialConfig()).ok[0]


def test_edge_candidates_spared_only_the_arm_test_are_counted_as_such(rng):
    """The edge type tests collisions itself; ranked with the arm test, the candidates the lazy
    arm test did not reach are untested by the arm only, and counted under that name (here all
    fit one batch: none), and every candidate is counted once."""
    from jaxzms.grasping.ranking import rank_grasps
    from jaxzms.sim.trial_world import TrialConfig

    cloud = _disk_top(rng, (0.15, 0.5 + 0.035 - 0.1), 0.1, 0.01, n=6000)
    g = rank_grasps(cloud, CFG, grasp_type="edge", top_k=1, arm=TrialConfig())
    assert len(g.score) == 1 and g.joints is not None and np.isfinite(g.joints).all()
    assert "collision_untested" not in g.rejected and g.rejected["arm_untested"] == 0
    assert g.feasible + sum(g.rejected.values()) == g.candidates
