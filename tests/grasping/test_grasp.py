"""Normals, LoCoMo candidates and scores against NumPy oracles; grasps on analytic shapes."""

import dataclasses
import json
import math

import jax
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import jaxzms
from jaxzms import grasping as grasp
from jaxzms.cloud import shapes
from jaxzms.kernels import locomo
from jaxzms.sim.gripper_specs import PRESETS, ROBOTIQ_2F85, ROBOTIQ_2F140, Gripper, pad_zms
from oracles import locomo_grasps, pca_normals
from tolerances import (
    ANTIPODAL_ATOL,
    BATCH_SCORE_RTOL,
    FLAT_PAD_REL,
    LOCOMO_ATOL,
    LOCOMO_RTOL,
    NORMAL_ALIGN_TOL,
    ROTATION_ATOL,
    SPHERE_NORMAL_MAX_ERR,
    SPHERE_NORMAL_MEDIAN_ERR,
    UNIT_NORMAL_ATOL,
)

# ----------------------------------------------------------------------------- normals

@pytest.mark.parametrize("kind", ["surface", "uniform"])
def test_normals_match_numpy_pca_on_fresh_random_clouds(rng, kind):
    if kind == "surface":
        pts = np.concatenate([shapes.sphere(3000, 0.04, seed=rng),
                              shapes.box(3000, (0.08, 0.05, 0.03), center=(0.12, 0, 0), seed=rng)])
    else:
        pts = rng.uniform(-0.05, 0.05, (4000, 3)).astype(np.float32)
    radius = 0.01
    res = jaxzms.normals(pts, radius)
    ref, count, gap = pca_normals(pts, radius)
    np.testing.assert_array_equal(res.count, count)
    ok = (count >= 3) & (gap > 0.05)  # a well-separated smallest eigenvalue defines the normal
    assert ok.mean() > 0.5
    assert np.all(1 - np.abs(np.sum(res.normal[ok] * ref[ok], axis=1)) < NORMAL_ALIGN_TOL)
    np.testing.assert_allclose(np.linalg.norm(res.normal[count >= 3], axis=1), 1, atol=UNIT_NORMAL_ATOL)


def test_normals_on_a_sphere_are_radial_and_oriented_towards_the_viewpoint():
    pts = shapes.fibonacci_sphere(20000, 0.05)
    res = jaxzms.normals(pts, 0.008, viewpoint=[0.0, 0.0, 0.0])
    radial = pts / np.linalg.norm(pts, axis=1, keepdims=True)
    # Oriented towards the centre: n = -radial, to the sampling's accuracy (the spiral's
    # spacing is uneven near its poles).
    err = np.linalg.norm(res.normal + radial, axis=1)
    assert np.max(err) < SPHERE_NORMAL_MAX_ERR and np.median(err) < SPHERE_NORMAL_MEDIAN_ERR
    assert np.all(res.curvature < 0.01)


def test_normals_bad_input_and_sparse_balls():
    with pytest.raises(ValueError, match="shape"):
        jaxzms.normals(np.zeros((5, 2)), 0.01)
    res = jaxzms.normals(np.array([[0, 0, 0], [1, 0, 0], [np.nan, 0, 0]], np.float32), 0.01)
    assert np.all(res.normal == 0) and res.count.tolist() == [1, 1, 0]


# ----------------------------------------------------------------------------- gripper

def test_flat_pads_have_zero_zms_and_presets_are_consistent():
    for g in PRESETS.values():
        pads = pad_zms(g, 0.016)
        assert pads.shape == (2, *g.pad_grid(), 3)
        assert np.all(pads[..., 0] == 0)  # nothing normal to a flat pad
        # In-plane: only grid points lying exactly on the ball's sphere, which float32 rounding
        # admits on one side and not the other (a regular grid has many): far below Sigma.
        assert np.abs(pads).max() < FLAT_PAD_REL * 0.016
    assert ROBOTIQ_2F85.stroke == 0.085 and ROBOTIQ_2F140.stroke == 0.140
    with pytest.raises(ValueError, match="stroke"):
        dataclasses.replace(ROBOTIQ_2F85, stroke=-1.0)
    with pytest.raises(ValueError, match="palm_size"):
        dataclasses.replace(ROBOTIQ_2F85, palm_size=(0.05, 0.05, 0.05))


def test_an_unpadded_finite_pad_sample_would_not_be_flat():
    # Why pad_zms samples a margin: the edge of a finite sample has an in-plane shift.
    pts, inner = ROBOTIQ_2F85.pad_points(margin=0.0)
    assert inner.all()
    edge = jaxzms.zms(pts, 0.016).norm.max()
    assert edge > 1e-3


# ----------------------------------------------------------------------------- kernels vs NumPy

def _random_scene(rng, n=1500):
    """Random points above the bench with random ZMS vectors, some invalid rows."""
    pts = np.column_stack([rng.uniform(0.3, 0.42, n), rng.uniform(-0.06, 0.06, n),
                           rng.uniform(0.005, 0.09, n)]).astype(np.float32)
    shift = rng.normal(0, 0.003, (n, 3)).astype(np.float32)
    valid = rng.uniform(size=n) > 0.05
    return pts, shift, valid


def test_scorer_matches_plain_numpy_on_random_clouds(rng):
    # A slim gripper in a sparse random cloud, so that both colliding and free candidates occur.
    g = Gripper(name="slim", stroke=0.085, min_width=0.0, pad_width=0.012, pad_height=0.012,
                finger_thickness=0.003, finger_length=0.01, palm_size=(0.092, 0.006, 0.006),
                pad_spacing=0.0024)  # an odd 5 x 5 pad grid: the contact point is mid-cell
    pts, shift, valid = _random_scene(rng, 400)
    m = 160
    first = rng.choice(np.flatnonzero(valid), m)
    second = rng.choice(np.flatnonzero(valid), m)
    keep = np.linalg.norm(pts[first] - pts[second], axis=1) > 0.01
    first, second = first[keep], second[keep]
    params = locomo.LocomoParams(gripper=g, rotations=5, contact_depth=0.03, clearance=0.001,
                                 min_contacts=1, contact_capacity=400, chunk=8)
    sigma = 0.004
    pads = rng.normal(0, 0.001, (2, *g.pad_grid(), 3)).astype(np.float32)  # non-flat pads too
    pairs = locomo.Pairs(first[:, None].astype(np.int32), second[:, None].astype(np.int32),
                         np.ones((len(first), 1), bool), np.ones((len(first), 1), np.float32))
    out = jax.device_get(jax.jit(locomo.score_grasps, static_argnames="params")(
        pts, shift, valid, pts, valid, pads, pairs, params=params,
        sigma_inv=np.eye(3, dtype=np.float32) / sigma**2))
    ref = locomo_grasps(pts, shift, valid, first, second, g, rotations=5, max_tilt=params.max_tilt,
                        contact_depth=0.03, clearance=0.001, min_contacts=1,
                        bench_z=0.0, weights=(0.5, 0.5), sigma=sigma, pad_shift=pads,
                        open_margin=params.open_margin)
    assert not out.overflow.any(), "the test must not overflow its capacities"
    # float32 against float64 box tests may part on a point lying on a box face: allow 1 %.
    agree = out.valid == ref["valid"]
    assert agree.mean() >= 0.99, (agree.mean(), out.reason[~agree])
    assert ref["valid"].sum() >= 5 and (~ref["valid"]).sum() >= 5, "test should mix outcomes"
    both = (out.valid & ref["valid"] & (out.contacts[..., 0] == ref["n1"])
            & (out.contacts[..., 1] == ref["n2"]))
    assert both.sum() >= 0.9 * ref["valid"].sum()
    np.testing.assert_allclose(out.score[both], ref["score"][both], rtol=LOCOMO_RTOL, atol=LOCOMO_ATOL)
    np.testing.assert_allclose(out.contact[..., 0][both], ref["c1"][both], rtol=LOCOMO_RTOL, atol=LOCOMO_ATOL)


def test_antipodal_pairs_are_the_most_antipodal_within_the_cone(rng):
    pts = rng.uniform(-0.05, 0.05, (600, 3)).astype(np.float32)
    nrm = rng.normal(size=(600, 3))
    nrm = (nrm / np.linalg.norm(nrm, axis=1, keepdims=True)).astype(np.float32)
    valid = np.ones(600, bool)
    params = locomo.LocomoParams(gripper=ROBOTIQ_2F85, num_anchors=40, partners=3, friction=math.tan(0.5))
    pairs = jax.device_get(locomo.antipodal_pairs(pts, nrm, valid, 3, params))
    anchors = pairs.first[:, 0]
    assert len(set(anchors.tolist())) == 40
    for a, ok, q in zip(anchors, pairs.ok, pairs.quality):
        d = pts.astype(np.float64) - pts[a]
        dist = np.linalg.norm(d, axis=1)
        u = d / np.maximum(dist, 1e-12)[:, None]
        c1 = np.abs(u @ nrm[a])
        c2 = np.abs(np.sum(u * nrm, axis=1))
        good = ((dist >= ROBOTIQ_2F85.min_width) & (dist <= 0.085) & (c1 >= math.cos(0.5))
                & (c2 >= math.cos(0.5)))
        best = np.sort(np.minimum(c1, c2)[good])[::-1][:3]
        np.testing.assert_allclose(q[ok], best[: ok.sum()], atol=ANTIPODAL_ATOL)
        assert ok.sum() == min(3, good.sum())
    # Anchors are drawn only where a pair can pass the tilt test: brute force, every point left
    # out has no partner within the cone whose chord an approach within max_tilt is perpendicular
    # to (a steeper tilt limit than the default's, so that many points are left out).
    params = locomo.LocomoParams(gripper=ROBOTIQ_2F85, num_anchors=40, partners=3, friction=math.tan(0.5),
                                 max_tilt_deg=30.0)
    anchors = jax.device_get(locomo.antipodal_pairs(pts, nrm, valid, 3, params)).first[:, 0]
    limit = params.max_tilt + params.cone + locomo.PAIRABLE_SLACK
    assert (np.abs(nrm[anchors, 2]) <= math.sin(limit) + 1e-6).all()
    left_out = np.flatnonzero(np.abs(nrm[:, 2]) > math.sin(limit) + 1e-6)
    assert len(left_out) > 50
    for a in left_out:
        d = pts.astype(np.float64) - pts[a]
        dist = np.linalg.norm(d, axis=1)
        u = d / np.maximum(dist, 1e-12)[:, None]
        cone = (dist > 0) & (np.abs(u @ nrm[a]) >= math.cos(params.cone))
        assert (np.abs(u[cone, 2]) > math.sin(params.max_tilt)).all()


# ----------------------------------------------------------------------------- analytic shapes

CFG = grasp.GraspConfig(voxel_size=0.003, radius=0.012)


def test_box_is_grasped_across_parallel_faces_never_on_an_edge(rng):
    size = np.array([0.06, 0.04, 0.08])
    pts = shapes.box(80000, size, center=(0.4, 0.0, 0.04), seed=rng)
    gs = grasp.rank_grasps(pts, CFG, top_k=10)
    assert len(gs.score) == 10
    for pos, rot, w in zip(gs.position, gs.rotation, gs.width):
        axis = rot[:, 0]
        k = int(np.argmax(np.abs(axis)))
        assert k in (0, 1), "closing across the two side-face pairs that fit the stroke"
        assert abs(axis[k]) > math.cos(math.radians(5)), axis
        assert abs(w - size[k]) < 0.003
        # Both contacts on face interiors, away from the edges by at least a voxel.
        for contact in (pos - axis * w / 2, pos + axis * w / 2):
            local = np.abs(contact - np.array([0.4, 0.0, 0.04]))
            others = [j for j in range(3) if j != k]
            assert np.all(local[others] < size[others] / 2 - 0.003), local


def test_cylinder_is_grasped_across_its_axis(rng):
    pts = shapes.cylinder(80000, 0.03, 0.12, center=(0.4, 0.0, 0.0), seed=rng)
    gs = grasp.rank_grasps(pts, CFG, top_k=10)
    assert len(gs.score) == 10
    for pos, rot, w in zip(gs.position, gs.rotation, gs.width):
        axis = rot[:, 0]
        assert abs(axis[2]) < math.sin(math.radians(10)), "closing axis across the cylinder axis"
        # The chord passes near the axis: the closing line's distance to the z axis at x=0.4.
        p = pos - np.array([0.4, 0.0, 0.0])
        horiz = np.cross(p[:2].tolist() + [0], axis / np.linalg.norm(axis))
        assert abs(horiz[2]) < 0.003
        assert abs(w - 0.06) < 0.004


def test_sphere_top_grasps_pass_through_the_centre(rng):
    centre = np.array([0.4, 0.0, 0.03])
    pts = shapes.sphere(80000, 0.03, center=centre, seed=rng)
    gs = grasp.rank_grasps(pts, CFG, top_k=10)
    assert len(gs.score) == 10
    for pos, rot in zip(gs.position, gs.rotation):
        axis = rot[:, 0]
        miss = np.linalg.norm(np.cross(centre - pos, axis))
        assert miss < 0.002, miss


def test_poses_are_proper_rotations_and_quaternions_match_them():
    pts = shapes.cylinder(30000, 0.03, 0.12, center=(0.4, 0.0, 0.0), seed=1)
    gs = grasp.rank_grasps(pts, CFG, top_k=5)
    for rot, q in zip(gs.rotation, gs.quaternion_xyzw):
        np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=ROTATION_ATOL)
        assert np.linalg.det(rot) > 0.999
        np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), rot, atol=ROTATION_ATOL)
        assert rot[2, 2] < -math.cos(math.radians(60)) + ROTATION_ATOL  # approach from above
    assert np.all(np.diff(gs.score) <= 0)


@pytest.mark.slow
def test_batch_equals_one_by_one():
    clouds = [shapes.cylinder(20000, 0.03, 0.12, center=(0.4, 0, 0), seed=2),
              shapes.box(20000, (0.05, 0.05, 0.05), center=(0.45, 0.05, 0.025), seed=3)]
    batch = grasp.rank_grasps_batch(clouds, CFG, top_k=5)
    for cloud, b in zip(clouds, batch):
        one = grasp.rank_grasps(cloud, CFG, top_k=5, exhaustive=True)
        # Same anchors and candidates; ZMS sums may differ in their last bits (summation order
        # follows the padded table size), so near-equal scores may swap places.
        assert (b.candidates, b.feasible, b.rejected) == (one.candidates, one.feasible, one.rejected)
        np.testing.assert_allclose(b.score, one.score, rtol=BATCH_SCORE_RTOL)


def test_config_checks():
    with pytest.raises(ValueError, match="weights"):
        grasp.GraspConfig(weights=(0.7, 0.7))
    with pytest.raises(ValueError, match="finite"):
        grasp.rank_grasps(np.full((10, 3), np.nan), CFG)


@pytest.mark.slow
def test_collision_with_a_neighbour_rejects_grasps():
    can = shapes.cylinder(30000, 0.03, 0.12, center=(0.4, 0.0, 0.0), seed=4)

    def on_wall_side(gs):
        # A contact on the can's +y side, where a finger would have to sit between can and wall.
        return sum(bool(c[1] > 0.025 and abs(c[0] - 0.4) < 0.01 and c[2] < 0.2)
                   for pos, rot, w in zip(gs.position, gs.rotation, gs.width)
                   for c in (pos - rot[:, 0] * w / 2, pos + rot[:, 0] * w / 2))

    assert on_wall_side(grasp.rank_grasps(can, CFG, top_k=200)) > 0
    # A tall wall 5 mm beside the can on +y: no finger fits between them.
    wall = shapes.box(40000, (0.2, 0.004, 0.2), center=(0.4, 0.037, 0.1), seed=5)
    crowded = grasp.rank_grasps(np.concatenate([can, wall]), CFG, top_k=200, exhaustive=True)
    assert len(crowded.score) > 0 and on_wall_side(crowded) == 0


def test_json_output_is_complete():
    pts = shapes.cylinder(20000, 0.03, 0.12, center=(0.4, 0.0, 0.0), seed=6)
    gs = grasp.rank_grasps(pts, CFG, top_k=3)
    doc = json.loads(json.dumps(gs.to_json(CFG)))
    assert doc["frame"] == "base_link" and len(doc["grasps"]) == 3
    row = doc["grasps"][0]
    assert set(row) >= {"position", "quaternion_xyzw", "width", "score", "contact_scores"}
    assert doc["gripper"]["name"] == "robotiq-2f85"


def test_lazy_collision_checks_give_the_exhaustive_top_k():
    can = shapes.cylinder(30000, 0.03, 0.12, center=(0.4, 0.0, 0.0), seed=7)
    wall = shapes.box(40000, (0.2, 0.004, 0.2), center=(0.4, 0.037, 0.1), seed=8)
    pts = np.concatenate([can, wall])
    lazy = grasp.rank_grasps(pts, CFG, top_k=20, min_separation=0.005)
    full = grasp.rank_grasps(pts, CFG, top_k=20, min_separation=0.005, exhaustive=True)
    np.testing.assert_array_equal(lazy.score, full.score)
    np.testing.assert_array_equal(lazy.position, full.position)
    assert full.rejected["collision"] > 0 and "collision_untested" not in full.rejected
    assert lazy.feasible <= full.feasible


def test_grasp_cli_writes_json_and_a_mesh_the_viewer_reads_back(tmp_path):
    import trimesh

    from jaxzms import cli, io

    pts = shapes.cylinder(30000, 0.03, 0.12, center=(0.4, 0.0, 0.0), seed=9)
    io.write_pcd(tmp_path / "can.pcd", pts)
    cli.main(["grasp", str(tmp_path / "can.pcd"), "--out", str(tmp_path / "g"), "--top-k", "4",
              "--voxel-size", "0.003", "--radius", "0.012"])
    doc = json.loads((tmp_path / "g" / "grasps.json").read_text())
    assert len(doc["grasps"]) == 4 and doc["grasps"][0]["rank"] == 1
    mesh = trimesh.load(tmp_path / "g" / "grasps.ply")
    assert len(mesh.faces) == 4 * 3 * 12  # fingers and palm: three boxes per grasp
    back, gripper = grasp.load_grasps(tmp_path / "g" / "grasps.json")
    assert gripper == ROBOTIQ_2F85
    np.testing.assert_allclose(back.position, [g["position"] for g in doc["grasps"]])
    with pytest.raises(SystemExit, match="jaxzms grasp"):
        cli.main(["grasp", str(tmp_path / "missing.pcd"), "--out", str(tmp_path / "g2")])
