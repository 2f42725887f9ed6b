"""Free / occupied / unknown space (kernels.occupancy) against NumPy oracles, and the unknown-
space collision test on a case whose answer is known: the space behind a box that one view
cannot see."""

import numpy as np
import pytest

from jaxzms import grasping as grasp
from jaxzms.kernels import gripper_sweep, occupancy
from jaxzms.kernels.camera import Intrinsics
from oracles import look_at

K = Intrinsics(fx=100.0, fy=100.0, cx=80.0, cy=60.0, width=160, height=120)
BOX = np.array([[0.375, -0.025, 0.0], [0.425, 0.025, 0.05]])
"""A 5 cm cube on the bench (base_link, m)."""


def render(pose) -> np.ndarray:
    """(H, W) z-depth of the box and the bench plane z = 0 (slab ray casting)."""
    u, v = np.meshgrid(np.arange(K.width) + 0.5, np.arange(K.height) + 0.5)
    d = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u)], -1) @ pose[:3, :3].T
    o = pose[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (BOX[0] - o) / d, (BOX[1] - o) / d
        near = np.nanmax(np.minimum(t0, t1), -1)
        far = np.nanmin(np.maximum(t0, t1), -1)
        t_box = np.where((far >= near) & (near > 0), near, np.inf)
        t_bench = np.where(d[..., 2] < 0, -o[2] / d[..., 2], np.inf)
    t = np.minimum(t_box, t_bench)
    return np.where(np.isfinite(t), t, 0.0).astype(np.float32)  # z-depth = t (ray z_cam = 1)


def seen_free_oracle(points, depth, poses, band):
    out = np.zeros(len(points), bool)
    for d, pose in zip(depth, poses):
        q = (points - pose[:3, 3]) @ pose[:3, :3]
        for i, (x, y, z) in enumerate(q):
            if z < 0.2:
                continue
            u, v = int(np.floor(K.fx * x / z + K.cx)), int(np.floor(K.fy * y / z + K.cy))
            if 0 <= u < K.width and 0 <= v < K.height and 0.2 <= d[v, u] <= 10.0 and z < d[v, u] - band:
                out[i] = True
    return out


def test_seen_free_matches_a_numpy_oracle_on_random_views(rng):
    poses = np.stack([look_at(np.array([0.4, 0, 0]) + rng.uniform([-0.5, -0.5, 0.3], [0.5, 0.5, 0.6]),
                              [0.4, 0.0, 0.02]) for _ in range(3)])
    depth = rng.uniform(0.0, 1.2, (3, K.height, K.width)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.1] = 0.0  # no measurement
    pts = rng.uniform([0.2, -0.2, 0.0], [0.6, 0.2, 0.3], (3000, 3)).astype(np.float32)
    got = np.asarray(occupancy.seen_free(pts, depth, poses, K, band=0.004))
    ref = seen_free_oracle(pts.astype(np.float64), depth, poses, 0.004)
    # float32 vs float64 projection can move a point across a pixel edge: allow a handful.
    assert np.mean(got != ref) < 2e-3 and ref.any() and (~ref).any()


def test_near_cloud_is_the_26_neighbourhood_of_the_occupied_voxels(rng):
    grid = occupancy.Grid(np.zeros(3, np.float32), 0.01, (8, 9, 7))
    pts = rng.uniform(0, [0.08, 0.09, 0.07], (15, 3)).astype(np.float32)
    got = np.asarray(occupancy.near_cloud(pts, np.ones(15, bool), grid)).reshape(grid.shape)
    idx = np.floor(pts / 0.01).astype(int)
    cell = np.stack(np.meshgrid(*[np.arange(s) for s in grid.shape], indexing="ij"), -1)
    ref = np.zeros(grid.shape, bool)
    for i in idx:
        ref |= np.all(np.abs(cell - i) <= 1, axis=-1)
    np.testing.assert_array_equal(got, ref)


def _visible_cloud(poses) -> np.ndarray:
    """Points on the box's faces that some view sees (not the bottom)."""
    g = np.linspace(0.0005, 0.0495, 40)
    a, b = np.meshgrid(g, g)
    a, b = a.ravel(), b.ravel()
    lo = BOX[0]
    faces = [np.c_[lo[0] + 0 * a, lo[1] + a, b], np.c_[lo[0] + 0.05 + 0 * a, lo[1] + a, b],
             np.c_[lo[0] + a, lo[1] + 0 * a, b], np.c_[lo[0] + a, lo[1] + 0.05 + 0 * a, b],
             np.c_[lo[0] + a, lo[1] + b, 0.05 + 0 * a]]
    pts = np.concatenate(faces)
    seen = np.zeros(len(pts), bool)
    for pose in poses:
        d = render(pose)
        q = (pts - pose[:3, 3]) @ pose[:3, :3]
        u = np.floor(K.fx * q[:, 0] / q[:, 2] + K.cx).astype(int)
        v = np.floor(K.fy * q[:, 1] / q[:, 2] + K.cy).astype(int)
        ok = (u >= 0) & (u < K.width) & (v >= 0) & (v < K.height)
        seen |= ok & (np.abs(q[:, 2] - d[np.clip(v, 0, K.height - 1), np.clip(u, 0, K.width - 1)]) < 0.003)
    return pts[seen].astype(np.float32)


@pytest.mark.parametrize("views", ["front", "front_and_back"])
def test_a_finger_through_space_no_view_saw_is_rejected(views):
    """A top-down grasp across the box (closing along x): its +x finger comes down behind the
    box. Seen from -x only, that space is the box's shadow (unknown) and the grasp is rejected;
    with a second view from +x the space is seen free and the grasp stands."""
    eyes = [np.array([0.0, 0.0, 0.4])] + ([np.array([0.8, 0.0, 0.4])] if views == "front_and_back" else [])
    poses = np.stack([look_at(e, [0.4, 0.0, 0.02]) for e in eyes])
    depth = np.stack([render(p) for p in poses])
    cloud = _visible_cloud(poses)
    cfg = grasp.GraspConfig()
    unknown = grasp.unknown_space(cloud, depth, poses, K, cfg)
    centre = np.array([[0.4, 0.0, 0.025]], np.float32)
    down_x = np.column_stack([[1, 0, 0], [0, -1, 0], [0, 0, -1]]).astype(np.float32)[None]
    width = np.array([0.05], np.float32)
    params = cfg.params(256)
    collide = gripper_sweep.candidate_collisions
    hits_cloud = bool(collide(cloud, np.ones(len(cloud), bool), centre, down_x, width, params)[0])
    hits_unknown = bool(collide(unknown, np.ones(len(unknown), bool), centre, down_x, width,
                                params)[0]) if len(unknown) else False
    assert not hits_cloud  # the visible cloud alone never rejects it
    assert hits_unknown == (views == "front")
