"""View-to-view registration in x, y and yaw (`kernels.view_align`): the trilinear sampler
against SciPy, the Gauss-Newton solve against SciPy's least squares, and the registration of
analytic views whose reported poses carry known planar errors."""

import jax
import numpy as np
import pytest
from scipy import ndimage, optimize

from jaxzms.kernels import tsdf, view_align
from jaxzms.kernels.camera import Intrinsics
from jaxzms.kernels.occupancy import Grid
from oracles import look_at

K = Intrinsics(300.0, 300.0, 79.5, 59.5, 160, 120)
BOX_CENTRE = np.array([0.40, 0.01, 0.025])
BOX_HALF = np.array([0.03, 0.015, 0.025])
BOX_YAW = np.radians(25.0)
GRID = tsdf.grid_over_box((0.33, -0.07, -0.01), (0.47, 0.09, 0.07), 0.002)
TRUNC = 0.008


def trilinear(volume, grid, points):
    """NumPy oracle: SciPy's order-1 interpolation in voxel-centre coordinates."""
    f = (points - grid.origin) / grid.voxel - 0.5
    return ndimage.map_coordinates(np.asarray(volume, np.float64), f.T, order=1, mode="nearest")


def test_sample_volume_matches_scipy_and_its_gradient_the_differences(rng):
    grid = Grid(np.array([0.1, -0.2, 0.0], np.float32), 0.003, (9, 11, 7))
    t = rng.uniform(-0.01, 0.01, grid.shape).astype(np.float32)
    w = np.full(grid.shape, 3.0, np.float32)
    vol = tsdf.TsdfVolume(t, w)
    lo = grid.origin + 0.5 * grid.voxel
    hi = grid.origin + (np.array(grid.shape) - 0.5) * grid.voxel
    pts = rng.uniform(lo + 1e-4, hi - 1e-4, (400, 3)).astype(np.float32)
    sdf, grad, ok = view_align.sample_volume(vol, grid, pts)
    assert bool(np.all(ok))
    np.testing.assert_allclose(sdf, trilinear(t, grid, pts.astype(np.float64)), atol=2e-7)
    h = 1e-5
    frac = ((pts - grid.origin) / grid.voxel - 0.5) % 1.0
    smooth = np.all((frac > 0.01) & (frac < 0.99), axis=1)  # the interpolant's kinks lie on cell faces
    assert smooth.sum() > 300
    for a in range(3):
        step = np.zeros(3)
        step[a] = h
        fd = (trilinear(t, grid, pts + step) - trilinear(t, grid, pts - step)) / (2 * h)
        np.testing.assert_allclose(np.asarray(grad)[smooth, a], fd[smooth], rtol=2e-3, atol=2e-3)
    # outside the centres' hull, or beside a voxel of too little weight: not ok, zeros
    w2 = w.copy()
    w2[4, 5, 3] = 1.0
    near = (grid.origin + (np.array([4, 5, 3]) + 0.7) * grid.voxel).astype(np.float32)
    far = hi + 0.01
    s2, g2, ok2 = view_align.sample_volume(tsdf.TsdfVolume(t, w2), grid, np.stack([near, far]))
    assert not bool(ok2.any()) and float(np.abs(s2).max()) == 0.0 and float(np.abs(g2).max()) == 0.0


def box_sdf(points):
    """Signed distance of the turned box (positive outside)."""
    c, s = np.cos(BOX_YAW), np.sin(BOX_YAW)
    rel = points - BOX_CENTRE
    local = np.stack([c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1], rel[..., 2]], -1)
    q = np.abs(local) - BOX_HALF
    return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(-1), 0)


def box_volume():
    centres = np.asarray(tsdf.voxel_centres(GRID), np.float64)
    d = np.clip(box_sdf(centres), -TRUNC, TRUNC).reshape(GRID.shape).astype(np.float32)
    return tsdf.TsdfVolume(d, np.full(GRID.shape, 4.0, np.float32))


def box_surface_points(rng, n=1500, margin=0.0):
    """Points on the box's side walls and top (no bottom: it stands on the bench), at least
    `margin` from the face's edges (where the trilinear field rounds the box's corners)."""
    c, s = np.cos(BOX_YAW), np.sin(BOX_YAW)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    local = rng.uniform(-1, 1, (n, 3)) * (BOX_HALF - margin)
    face = rng.integers(0, 5, n)
    axis, sign = face // 2, np.where(face % 2, 1.0, -1.0)
    axis = np.where(face == 4, 2, axis)
    sign = np.where(face == 4, 1.0, sign)
    local[np.arange(n), axis] = sign * BOX_HALF[axis]
    return local @ rot.T + BOX_CENTRE


@pytest.mark.parametrize("offset", [(0.0015, -0.001, np.radians(0.4)), (-0.002, 0.0025, np.radians(-0.6))])
def test_align_to_volume_recovers_a_known_planar_offset(rng, offset):
    pts = box_surface_points(rng, margin=2 * GRID.voxel)  # the known answer holds where the field is the box
    pivot = BOX_CENTRE + np.array([0.005, -0.004, 0.0])
    wrong = np.asarray(view_align.planar_transform(np.array(offset, np.float32), pivot), np.float64)
    moved = (pts @ wrong[:3, :3].T + wrong[:3, 3]).astype(np.float32)
    vol = box_volume()
    params, info, used, before, after = view_align.align_to_field(
        moved, np.ones(len(pts), bool), lambda p: view_align.sample_volume(vol, GRID, p), pivot,
        band=TRUNC / 2, iterations=10)
    fix = np.asarray(view_align.planar_transform(params, pivot), np.float64) @ wrong
    assert np.abs(fix[:2, 3] + fix[:2, :2] @ pivot[:2] - pivot[:2]).max() < 1e-4  # pivot back within 0.1 mm
    assert abs(np.degrees(np.arctan2(fix[1, 0], fix[0, 0]))) < 0.06  # of 0.4-0.6 degrees
    assert int(used) > 0.9 * len(pts) and float(after) < 0.05 * float(before)
    assert np.all(np.linalg.eigvalsh(np.asarray(info, np.float64)) > 0)  # a box fixes x, y and yaw


def test_the_solve_equals_scipy_least_squares_on_the_same_objective(rng):
    """Without the Huber weights and the damping the steps minimise sum sdf(T p)^2: the same
    minimum SciPy's Levenberg-Marquardt finds on the NumPy trilinear objective."""
    pts = box_surface_points(rng, 800)
    pivot = BOX_CENTRE.copy()
    wrong = np.asarray(view_align.planar_transform(np.array([0.001, 0.0007, 0.004], np.float32), pivot))
    moved = pts @ wrong[:3, :3].T + wrong[:3, 3]
    vol = box_volume()
    # noise on the volume so the minimum is not exactly the truth: a real least-squares problem
    noisy = tsdf.TsdfVolume(vol.tsdf + rng.normal(0, 3e-4, GRID.shape).astype(np.float32), vol.weight)
    params, *_ = view_align.align_to_field(moved.astype(np.float32), np.ones(len(pts), bool),
                                           lambda p: view_align.sample_volume(noisy, GRID, p), pivot,
                                           band=TRUNC / 2, iterations=12, huber=1.0, damping=0.0)

    def residual(q):
        c, s = np.cos(q[2]), np.sin(q[2])
        rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        p = (moved - pivot) @ rot.T + pivot + np.array([q[0], q[1], 0])
        return trilinear(noisy.tsdf, GRID, p)

    ref = optimize.least_squares(residual, np.zeros(3), method="lm", x_scale=[1e-3, 1e-3, 1e-2]).x
    np.testing.assert_allclose(np.asarray(params)[:2], ref[:2], atol=2e-5)
    np.testing.assert_allclose(np.asarray(params)[2], ref[2], atol=2e-4)


PLANE_N = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
PLANE_C = 0.02


def plane_hit_depth(pose, u, v, k=K):
    """z-depth at which the ray through (continuous) pixel (u, v) meets the plane n.x = c."""
    ray = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], -1) @ pose[:3, :3].T
    return (PLANE_C - pose[:3, 3] @ PLANE_N) / (ray @ PLANE_N)


def test_sample_view_is_exact_on_a_plane_between_pixels(rng):
    """Inverse-depth interpolation is exact across a plane: the sampled sdf equals the analytic
    D(u, v) - z_cam at sub-pixel projections, its gradient the analytic one's differences."""
    pose = look_at(np.array([0.55, 0.1, 0.35]), np.array([0.4, 0.0, 0.02]))
    u, v = np.meshgrid(np.arange(K.width, dtype=float), np.arange(K.height, dtype=float))
    depth = plane_hit_depth(pose, u, v).astype(np.float32)
    uu = rng.uniform(5, K.width - 6, 300)
    vv = rng.uniform(5, K.height - 6, 300)
    ray = np.stack([(uu - K.cx) / K.fx, (vv - K.cy) / K.fy, np.ones_like(uu)], -1) @ pose[:3, :3].T
    on = pose[:3, 3] + ray * plane_hit_depth(pose, uu, vv)[:, None]  # on the plane, inside the image
    pts = on + PLANE_N * rng.uniform(-0.002, 0.002, (300, 1))  # inside the band

    def analytic(p):
        q = (p - pose[:3, 3]) @ pose[:3, :3]
        uu, vv = K.fx * q[:, 0] / q[:, 2] + K.cx, K.fy * q[:, 1] / q[:, 2] + K.cy
        return plane_hit_depth(pose, uu, vv) - q[:, 2]

    sdf, grad, ok = view_align.sample_view(depth, pose.astype(np.float32), K, pts.astype(np.float32),
                                           trunc=TRUNC)
    assert bool(np.all(ok))
    np.testing.assert_allclose(np.asarray(sdf), analytic(pts), atol=3e-6)
    h = 1e-5
    for a in range(3):
        step = np.zeros(3)
        step[a] = h
        fd = (analytic(pts + step) - analytic(pts - step)) / (2 * h)
        np.testing.assert_allclose(np.asarray(grad)[:, a], fd, atol=2e-2)
    # behind the surface by more than trunc, outside the image, or beside a hole: not ok
    behind = pts[:1] - PLANE_N * 0.02
    holed = depth.copy()
    q = (pts[1] - pose[:3, 3]) @ pose[:3, :3]
    holed[int(K.fy * q[1] / q[2] + K.cy), int(K.fx * q[0] / q[2] + K.cx)] = 0.0
    _, _, ok2 = view_align.sample_view(holed, pose.astype(np.float32), K,
                                       np.stack([behind[0], pts[1], pts[2] + [1.0, 0, 0]]).astype(np.float32),
                                       trunc=TRUNC)
    assert not bool(np.asarray(ok2).any())


def test_pose_graph_equals_constrained_least_squares(rng):
    """The graph's solve against NumPy's lstsq on the stacked whitened measurements plus the
    zero-mean rows, on random measurements and informations (some pairs missing)."""
    v = 5
    c = rng.normal(0, 1e-3, (v, v, 3))
    a = rng.normal(size=(v, v, 3, 3))
    h = np.einsum("uvij,uvkj->uvik", a, a) + 0.1 * np.eye(3)
    h[0, 3] = h[3, 0] = h[2, 4] = 0.0
    x = np.asarray(view_align.solve_pose_graph(c, h, damping=0.0), np.float64)
    rows, rhs = [], []
    for u in range(v):
        for w in range(v):
            if u == w or not h[u, w].any():
                continue
            white = np.linalg.cholesky(h[u, w]).T  # r^T H r = |L^T r|^2
            block = np.zeros((3, 3 * v))
            block[:, 3 * u: 3 * u + 3] = white
            block[:, 3 * w: 3 * w + 3] = -white
            rows.append(block)
            rhs.append(white @ c[u, w])
    rows.append(np.tile(np.eye(3), v) * 1e3)  # sum x = 0, heavily weighted
    rhs.append(np.zeros(3))
    ref = np.linalg.lstsq(np.concatenate(rows), np.concatenate(rhs), rcond=None)[0].reshape(v, 3)
    np.testing.assert_allclose(x, ref, atol=2e-6 * np.abs(ref).max() * 1e3)
    np.testing.assert_allclose(x.sum(0), 0.0, atol=1e-8)


def box_depth(pose, k=K):
    """(H, W) z-depth of the turned box on the bench plane z = 0 (ray-box slabs)."""
    u, v = np.meshgrid(np.arange(k.width, dtype=float), np.arange(k.height, dtype=float))
    ray = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], -1)
    d = ray @ pose[:3, :3].T
    c, s = np.cos(BOX_YAW), np.sin(BOX_YAW)
    to_local = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
    o = to_local @ (pose[:3, 3] - BOX_CENTRE)
    dl = d @ to_local.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-BOX_HALF - o) / dl
        t2 = (BOX_HALF - o) / dl
        near = np.minimum(t1, t2).max(-1)
        far = np.maximum(t1, t2).min(-1)
        bench = np.where(d[..., 2] < 0, -pose[2, 3] / d[..., 2], 0.0)
    hit = (near <= far) & (near > 0)
    return np.where(hit, near, bench).astype(np.float32)


def ring_views(n=6):
    poses = []
    for i in range(n):
        el, az = np.radians(55 if i % 2 else 40), 2 * np.pi * i / n + 0.3
        eye = BOX_CENTRE + 0.3 * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        poses.append(look_at(eye, BOX_CENTRE))
    poses = np.stack(poses)
    return np.stack([box_depth(p) for p in poses]), poses


@pytest.fixture(scope="module")
def registered():
    return jax.jit(lambda d, p: view_align.register_views(d, p, K, GRID, trunc=TRUNC, above=0.003))


def test_a_view_that_sees_nothing_above_the_bench_keeps_its_pose(registered):
    depth, true = ring_views()
    depth = depth.copy()
    depth[2] = 0.0  # view 2 returns nothing
    poses, info = registered(depth, true.astype(np.float32))
    assert int(info.points[2]) == 0 and not np.asarray(info.pairs)[:, 2].any()
    np.testing.assert_allclose(np.asarray(poses)[2], true[2], atol=1e-6)


def test_subsample_keeps_every_point_under_capacity_and_spreads_over_it(rng):
    mask = rng.random(5000) < 0.3
    pts = rng.normal(size=(5000, 3)).astype(np.float32)
    sub, keep = view_align.subsample(pts, mask, 8192)
    assert int(keep.sum()) == mask.sum()
    sub, keep = view_align.subsample(pts, mask, 500)
    assert int(keep.sum()) == 500
    rows = {tuple(r) for r in np.asarray(sub)[np.asarray(keep)]}
    assert rows <= {tuple(r) for r in pts[mask]}
    index = np.flatnonzero(mask)
    chosen = [i for i in index if tuple(pts[i]) in rows]
    assert np.median(chosen) == pytest.approx(np.median(index), rel=0.15)  # not one end of the image
