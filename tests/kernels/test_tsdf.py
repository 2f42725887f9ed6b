"""TSDF fusion (kernels.tsdf) against a NumPy loop oracle on random views, and on a sphere ray
cast in NumPy: the fused surface lies on the sphere within half a voxel and its gradient
normals are the sphere's radial directions."""

import dataclasses

import jax
import numpy as np
import pytest

from jaxzms.kernels import tsdf
from jaxzms.kernels.camera import Intrinsics
from jaxzms.kernels.occupancy import Grid
from jaxzms.kernels.overflow import INEXACT, Overflow
from oracles import look_at

K_SMALL = Intrinsics(fx=40.0, fy=40.0, cx=15.5, cy=11.5, width=32, height=24)
K_SPHERE = Intrinsics(fx=600.0, fy=600.0, cx=79.5, cy=79.5, width=160, height=160)
CENTRE = np.array([0.40, 0.0, 0.05])
RADIUS = 0.03
MISMATCH_FRACTION = 1e-3
"""Voxels whose nearest pixel may differ between the kernel and the oracle: a projection within
an ulp of a pixel boundary (u = k + 0.5) rounds either way in float32 (XLA may fuse the divide
differently); such a voxel reads another pixel, which is no error of the fusion."""
TSDF_ATOL = 2e-7
"""Fused sdf, metres: float32 running averages of values <= trunc (a few cm), in the same order
in both: a few roundings of ~3e-9."""
SURFACE_TOL_VOXELS = 0.5
"""The bound: every crossing within half a voxel of the true surface (at trunc = 2 voxels; a
wider band biases a convex surface outward: views at grazing incidence drop the voxels just
inside (sdf < -trunc along their ray) but keep those just outside; on this sphere at 2 mm the
largest error is ~0.35 voxel at trunc 2, ~0.8 at trunc 4 where 99 % stay within 0.5)."""
NORMAL_MEDIAN_DEG, NORMAL_P90_DEG = 8.0, 20.0
"""Gradient normals of a 2 mm grid (band 4 voxels) on a 3 cm sphere, measured ~6 deg median and
~16 deg at the 90th percentile: a projective sdf's gradient is parallel to the normal only
where the same views fuse into every voxel of the stencil; views entering and leaving the
average (grazing views dropped behind the surface, silhouettes) tilt it by a few degrees."""


def oracle(depth, poses, k, grid, trunc, weighting, depth_min=0.2, depth_max=10.0):
    """The textbook loop: every view, every voxel, float32 arithmetic in the kernel's order."""
    f32 = np.float32
    nx, ny, nz = grid.shape
    t = np.zeros(grid.shape, f32)
    w = np.zeros(grid.shape, f32)
    for d, pose in zip(depth, poses):
        rot, tr = pose[:3, :3].astype(f32), pose[:3, 3].astype(f32)
        for i in range(nx):
            for j in range(ny):
                for m in range(nz):
                    c = grid.origin + (np.array([i, j, m], f32) + f32(0.5)) * f32(grid.voxel)
                    q = (c.astype(f32) - tr) @ rot
                    if q[2] <= 0:
                        continue
                    u = int(np.round(f32(k.fx) * q[0] / q[2] + f32(k.cx)))
                    v = int(np.round(f32(k.fy) * q[1] / q[2] + f32(k.cy)))
                    if not (0 <= u < k.width and 0 <= v < k.height):
                        continue
                    z = d[v, u]
                    if not (np.isfinite(z) and z > 0 and depth_min <= z <= depth_max):
                        continue  # no depth: unknown, not free
                    s = f32(z - q[2])
                    if s < -trunc:
                        continue
                    wv = f32(1.0) if weighting == "constant" else f32(1.0) / f32(z) ** 2
                    s = min(s, f32(trunc))
                    t[i, j, m] = (w[i, j, m] * t[i, j, m] + wv * s) / (w[i, j, m] + wv)
                    w[i, j, m] += wv
    return t, w


@pytest.mark.parametrize("weighting", ["constant", "inverse_square"])
def test_integrate_matches_a_numpy_loop_on_random_views(rng, weighting):
    grid = Grid(np.array([0.36, -0.04, 0.0], np.float32), 0.01, (8, 9, 6))
    views = 4
    poses = np.stack([look_at(np.array([0.4, 0, 0]) + rng.uniform([-0.3, -0.3, 0.35], [0.3, 0.3, 0.6]),
                              [0.4, 0.0, 0.03] + rng.uniform(-0.02, 0.02, 3)) for _ in range(views)])
    dist = np.linalg.norm(poses[:, :3, 3] - [0.4, 0, 0.03], axis=1)
    depth = (dist[:, None, None] + rng.uniform(-0.05, 0.05, (views, K_SMALL.height, K_SMALL.width)))
    depth = depth.astype(np.float32)
    hole = rng.random(depth.shape)
    depth[hole < 0.1] = 0.0
    depth[(hole >= 0.1) & (hole < 0.15)] = np.nan
    depth[-1] = 0.0  # a view with no returns says nothing: it must change no voxel
    trunc = 0.03
    vol = jax.jit(lambda d, p: tsdf.integrate(d, p, K_SMALL, grid, trunc=trunc, weighting=weighting))(
        depth, poses)
    t_ref, w_ref = oracle(depth, poses, K_SMALL, grid, trunc, weighting)
    t, w = np.asarray(vol.tsdf), np.asarray(vol.weight)
    same = np.isclose(w, w_ref, rtol=1e-6, atol=0) & np.isclose(t, t_ref, rtol=0, atol=TSDF_ATOL)
    assert (~same).mean() <= MISMATCH_FRACTION, np.argwhere(~same)[:5]
    assert (w_ref > 0).mean() > 0.2 and (w_ref == 0).any()  # the case tests both branches
    assert np.all(np.abs(t) <= trunc + 1e-7) and np.all(t[w == 0] == 0)
    # Folding the views in two calls (volume=) is the same running average.
    half = tsdf.integrate(depth[:2], poses[:2], K_SMALL, grid, trunc=trunc, weighting=weighting)
    both = tsdf.integrate(depth[2:], poses[2:], K_SMALL, grid, trunc=trunc, weighting=weighting, volume=half)
    np.testing.assert_allclose(both.tsdf, vol.tsdf, atol=TSDF_ATOL)
    np.testing.assert_allclose(both.weight, vol.weight, rtol=1e-6)


def sphere_depth(pose, k=K_SPHERE, centre=CENTRE, radius=RADIUS) -> np.ndarray:
    """(H, W) z-depth of a sphere floating over the bench plane z = 0 (0 where a ray hits
    neither), rays through integer pixel centres."""
    u, v = np.meshgrid(np.arange(k.width, dtype=float), np.arange(k.height, dtype=float))
    ray = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], -1)  # z_cam = 1
    d = ray @ pose[:3, :3].T
    oc = pose[:3, 3] - centre
    a = np.sum(d * d, -1)
    b = 2 * d @ oc
    disc = b * b - 4 * a * (oc @ oc - radius**2)
    s = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)  # s is z-depth: the ray has z_cam = 1
    with np.errstate(divide="ignore", invalid="ignore"):
        bench = np.where(d[..., 2] < 0, -pose[2, 3] / d[..., 2], 0.0)
    return np.where(disc > 0, s, bench).astype(np.float32)


def sphere_views(rng, n=8):
    dirs = []
    for i in range(n):  # a ring above, a ring from the side, random yaw: all of the sphere seen
        el = np.radians(65 if i % 2 else 20) + rng.uniform(-0.1, 0.1)
        az = 2 * np.pi * i / n + rng.uniform(-0.2, 0.2)
        dirs.append([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    poses = np.stack([look_at(CENTRE + 0.3 * np.array(d), CENTRE) for d in dirs])
    return np.stack([sphere_depth(p) for p in poses]), poses


def test_fused_sphere_lies_on_the_sphere_with_radial_normals(rng):
    depth, poses = sphere_views(rng)
    voxel = 0.002
    grid = tsdf.grid_over_box(CENTRE - 0.04, CENTRE + 0.04, voxel)
    run = jax.jit(lambda d, p, trunc: tsdf.extract_surface(
        tsdf.integrate(d, p, K_SPHERE, grid, trunc=trunc), grid, max_points=1 << 14, max_jump=trunc),
        static_argnums=2)
    wide = run(depth, poses, 4 * voxel)
    r_wide = np.linalg.norm(np.asarray(wide.points)[: int(wide.count)] - CENTRE, axis=1)
    assert np.percentile(np.abs(r_wide - RADIUS), 99) <= SURFACE_TOL_VOXELS * voxel
    s = run(depth, poses, 2 * voxel)
    n = int(s.count)
    assert 0 < n <= 1 << 14 and int(s.flags) == 0 and s.valid.sum() == n
    p = np.asarray(s.points)[:n]
    r = np.linalg.norm(p - CENTRE, axis=1)
    assert np.abs(r - RADIUS).max() <= SURFACE_TOL_VOXELS * voxel, np.abs(r - RADIUS).max()
    # The crossings cover the sphere: 0.80-0.85 per voxel face of its area over 16 seeds; the
    # views (20 and 65 deg elevation, random yaw) never see a cap below 50-64 deg south, up to 12 %
    # of the area, so the bound is 0.75 (half the sphere missed would give ~0.42).
    assert n > 0.75 * (4 * np.pi * RADIUS**2 / voxel**2)
    # Normals need the band wider than the gradient's stencil: at 2 voxels the neighbours
    # saturate at +-trunc; they are checked on the 4-voxel band.
    ok = np.asarray(wide.normal_valid)[: int(wide.count)]
    assert ok.mean() > 0.95
    pw = np.asarray(wide.points)[: int(wide.count)]
    radial = (pw - CENTRE) / r_wide[:, None]
    normals = np.asarray(wide.normals)[: int(wide.count)][ok]
    ang = np.degrees(np.arccos(np.clip(np.sum(normals * radial[ok], 1), -1, 1)))
    assert np.median(ang) < NORMAL_MEDIAN_DEG and np.percentile(ang, 90) < NORMAL_P90_DEG, ang


def test_surface_overflow_is_flagged_not_hidden(rng):
    depth, poses = sphere_views(rng, n=4)
    grid = tsdf.grid_over_box(CENTRE - 0.04, CENTRE + 0.04, 0.004)
    vol = tsdf.integrate(depth, poses, K_SPHERE, grid, trunc=0.012)
    full = tsdf.extract_surface(vol, grid, max_points=1 << 13, max_jump=0.012)
    cut = tsdf.extract_surface(vol, grid, max_points=64, max_jump=0.012)
    assert int(full.flags) == 0 and int(cut.count) == int(full.count) > 64
    assert int(cut.flags) & Overflow.VOXELS_FULL and cut.valid.all()
    np.testing.assert_array_equal(cut.points, full.points[:64])


def test_unobserved_voxels_make_no_surface():
    """A view's silhouette: +trunc (seen free) beside voxels no view reached is no crossing, and
    no view at all leaves the volume empty."""
    grid = tsdf.grid_over_box(CENTRE - 0.04, CENTRE + 0.04, 0.004)
    depth = np.zeros((2, K_SPHERE.height, K_SPHERE.width), np.float32)
    poses = np.stack([look_at(CENTRE + [0, 0, 0.3], CENTRE + [0.01, 0, 0])] * 2)
    vol = tsdf.integrate(depth, poses, K_SPHERE, grid, trunc=0.012)
    assert not np.asarray(vol.weight).any()
    assert int(tsdf.extract_surface(vol, grid, max_points=16).count) == 0


def test_grid_over_box_tiles_the_box():
    g = tsdf.grid_over_box([0.3, -0.1, -0.01], [0.5, 0.1, 0.14], 0.0015, multiple=8)
    assert all(s % 8 == 0 for s in g.shape)
    hi = g.origin + np.array(g.shape) * g.voxel
    assert np.all(hi >= [0.5, 0.1, 0.14]) and np.all(hi - [0.5, 0.1, 0.14] < 8 * 0.0015 + 1e-9)
    with pytest.raises(ValueError, match="lower < upper"):
        tsdf.grid_over_box([0, 0, 0], [0, 1, 1], 0.01)


def test_scan_pipeline_fuses_noisy_views_into_a_thinner_surface(rng):
    """`CloudConfig(fusion="tsdf")` on the cloud pipeline: the bench plane goes with the z crop,
    the sphere's cloud is on its surface, and 1 mm of depth noise fused over eight views leaves
    less than half the RMS radial error of the views' union (fusion "none")."""
    from jaxzms.cloud import pipeline

    depth, poses = sphere_views(rng)
    noisy = depth + np.where(depth > 0, rng.normal(0, 0.001, depth.shape), 0).astype(np.float32)
    box = pipeline.TsdfConfig(voxel=0.002, trunc=0.006, box_lower=tuple(CENTRE - [0.045, 0.045, 0.06]),
                              box_upper=tuple(CENTRE + 0.045), max_points=1 << 15)
    errors = {}
    for fusion in ("none", "tsdf"):
        config = pipeline.CloudConfig(intrinsics=K_SPHERE, fusion=fusion, tsdf=box)
        res, _ = pipeline.run_scan_clouds(noisy[None], poses[None], 0.001, 0.004, config)
        p = res.points[0][: int(res.count[0])]
        assert not int(res.flags[0]) & INEXACT and len(p) > 1000 and p[:, 2].min() >= config.z_crop[0]
        errors[fusion] = np.sqrt(np.mean((np.linalg.norm(p - CENTRE, axis=1) - RADIUS) ** 2))
        if fusion == "tsdf":
            assert res.view_counts[0].shape == (4, len(poses)) and res.view_counts[0][1:, 1:].sum() == 0
            assert config.fusion_json()["kind"] == "tsdf" and config.fusion_json()["trunc"] == 0.006
    assert errors["tsdf"] < 0.5 * errors["none"], errors
    # a surface past its capacity is its own error (the cloud's capacities cannot fix it)
    from jaxzms.cloud.capacity import CapacityError

    small = pipeline.CloudConfig(intrinsics=K_SPHERE, fusion="tsdf",
                                 tsdf=dataclasses.replace(box, max_points=64))
    with pytest.raises(CapacityError, match="SURFACE_FULL.*--tsdf-max-points"):
        pipeline.run_scan_clouds(noisy[None], poses[None], 0.001, 0.004, small)
    # The default ("auto") is the thesis's construction on exact depth and fuses noisy depth.
    assert not pipeline.CloudConfig().fuses and pipeline.CloudConfig(noise_px=0.08).fuses
    assert pipeline.CloudConfig().with_noisy_depth(True).fuses
    assert not pipeline.CloudConfig(fusion="none").with_noisy_depth(True).fuses
    with pytest.raises(ValueError, match="fusion"):
        pipeline.CloudConfig(fusion="mesh")



def test_points_past_the_box_are_the_views_own_with_outside_views(rng):
    """`TsdfConfig.outside`: a grid holding about half the sphere (x below x_c + 1.6 cm) fuses that
    part in both modes; "drop" loses the rest, "views" keeps it as the views saw it (exact depth:
    on the sphere), and the fused part is the same cloud either way."""
    from jaxzms.cloud import pipeline

    depth, poses = sphere_views(rng)
    clouds = {}
    for outside in ("drop", "views"):
        box = pipeline.TsdfConfig(voxel=0.002, trunc=0.006, box_lower=tuple(CENTRE - [0.045, 0.045, 0.06]),
                                  box_upper=(CENTRE[0] + rng.uniform(-0.01, 0.0), *(CENTRE[1:] + 0.045)),
                                  max_points=1 << 15, outside=outside)
        grid = box.grid()  # its box rounded up to blocks of 8 voxels: the extent that counts
        cut = float(grid.origin[0]) + grid.shape[0] * grid.voxel
        assert cut < CENTRE[0] + 0.016
        config = pipeline.CloudConfig(intrinsics=K_SPHERE, fusion="tsdf", tsdf=box)
        res, _ = pipeline.run_scan_clouds(depth[None], poses[None], 0.001, 0.004, config)
        assert not int(res.flags[0]) & INEXACT
        clouds[outside] = res.points[0][: int(res.count[0])]
    drop, views = clouds["drop"], clouds["views"]
    assert drop[:, 0].max() <= cut + 0.001  # within the box (and the final voxel's rounding)
    past = views[views[:, 0] > cut + 0.001]
    assert len(past) > 0.3 * len(drop)  # the far half of the sphere, seen by the views
    np.testing.assert_allclose(np.linalg.norm(past - CENTRE, axis=1), RADIUS, atol=0.0006)
    near = lambda c: c[c[:, 0] < cut - 0.002]  # noqa: E731  (clear of the box's face)
    key = lambda c: c[np.lexsort(c.T)]  # noqa: E731
    np.testing.assert_array_equal(key(near(drop)), key(near(views)))


def test_noisy_bench_past_the_box_is_dropped_and_the_part_kept(rng):
    """`TsdfConfig.outside = "views"` on noisy depth (sigma_z = z^2 sigma_d / (f b) per pixel; sigma_d
    1 px, so that this small scene's bench, 0.3-0.7 m away, reads as noisy as a D435's 1.2 m away):
    the bench the views see past the box is cut within `OUTSIDE_SIGMAS` sigma_z of its top and
    past `outside_margin`; the same depth with the cut off (sigma_d 0, a margin of 10 m) keeps
    hundreds of bench points there. The sphere's half past the box is kept either way."""
    from jaxzms.cloud import pipeline

    depth, poses = sphere_views(rng)
    sigma = depth**2 * 1.0 / (K_SPHERE.fx * 0.05)
    noisy = (depth + np.where(depth > 0, rng.normal(size=depth.shape) * sigma, 0)).astype(np.float32)
    lower = tuple(CENTRE - [0.045, 0.045, 0.06])
    upper = (CENTRE[0] + rng.uniform(-0.01, 0.0), *(CENTRE[1:] + 0.045))
    margin = rng.uniform(0.005, 0.012)  # the sphere reaches ~0.027 m past the grid: cut there
    got = {}
    for cut, (noise_px, keep) in {"on": (1.0, margin), "off": (0.0, 10.0)}.items():
        box = pipeline.TsdfConfig(voxel=0.002, trunc=0.006, box_lower=lower, box_upper=upper,
                                  max_points=1 << 15, outside="views", outside_noise_px=noise_px,
                                  outside_margin=keep)
        grid = box.grid()
        lo = np.asarray(grid.origin[:2]) - 0.001
        hi = lo + np.asarray(grid.shape[:2]) * grid.voxel + 0.002
        config = pipeline.CloudConfig(intrinsics=K_SPHERE, fusion="tsdf", tsdf=box, baseline=0.05)
        res, _ = pipeline.run_scan_clouds(noisy[None], poses[None], 0.001, 0.004, config)
        pts = res.points[0][: int(res.count[0])]
        past = pts[~np.all((pts[:, :2] >= lo) & (pts[:, :2] <= hi), axis=1)]
        got[cut] = (past, lo, hi)
    past, lo, hi = got["on"]
    bench = past[:, 2] < 0.01
    assert bench.sum() <= 3, past[bench]
    within = lambda c: np.all((c[:, :2] >= lo - margin - 0.001) & (c[:, :2] <= hi + margin + 0.001), 1)  # noqa: E731
    assert within(past).all()
    off = got["off"][0]
    assert (off[:, 2] < 0.01).sum() > 100  # the cut is what removed them
    assert (~within(off) & (off[:, 2] > 0.015)).sum() > 50  # and the margin the sphere's far side
    # sigma_d 1 px: the sphere's raw points scatter ~3 mm about it
    on_sphere = np.abs(np.linalg.norm(past - CENTRE, axis=1) - RADIUS) < 0.01
    assert on_sphere.sum() > 0.95 * len(past) and on_sphere.sum() > 100


def test_fused_sphere_matches_open3ds_tsdf_integration(rng):
    """The same views fused by Open3D's `t.geometry.VoxelBlockGrid` (its TSDF integration, same
    voxel and truncation, a voxel seen by one view kept): ours lies within a voxel of Open3D's
    surface, most of Open3D's within a voxel of ours, and both on the sphere within a voxel."""
    o3d = pytest.importorskip("open3d", exc_type=ImportError)
    from scipy.spatial import cKDTree

    o3c = o3d.core
    depth, poses = sphere_views(rng)
    voxel, trunc = 0.002, 0.006
    grid = tsdf.grid_over_box(CENTRE - 0.045, CENTRE + 0.045, voxel)
    s = tsdf.extract_surface(tsdf.integrate(depth, poses, K_SPHERE, grid, trunc=trunc), grid,
                             max_points=1 << 15, max_jump=trunc)
    ours = np.asarray(s.points)[: int(s.count)]
    k = K_SPHERE
    intr = o3c.Tensor([[k.fx, 0, k.cx], [0, k.fy, k.cy], [0, 0, 1]], o3c.float64)
    vbg = o3d.t.geometry.VoxelBlockGrid(attr_names=("tsdf", "weight"), attr_dtypes=(o3c.float32, o3c.float32),
                                        attr_channels=((1), (1)), voxel_size=voxel, block_resolution=8,
                                        block_count=20000, device=o3c.Device("CPU:0"))
    for d, pose in zip(depth, poses):
        img = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(d, np.float32)))
        extr = o3c.Tensor(np.linalg.inv(pose), o3c.float64)
        blocks = vbg.compute_unique_block_coordinates(img, intr, extr, 1.0, 1.0, trunc / voxel)
        vbg.integrate(blocks, img, intr, extr, 1.0, 1.0, trunc / voxel)
    theirs = vbg.extract_point_cloud(weight_threshold=0.5).point.positions.numpy()  # > 0.5: one view
    theirs = theirs[np.all(np.abs(theirs - CENTRE) <= 0.045, 1)]  # our grid's box
    assert len(ours) > 1000 and len(theirs) > 1000
    to_theirs = cKDTree(theirs).query(ours)[0]
    to_ours = cKDTree(ours).query(theirs)[0]
    assert np.percentile(to_theirs, 99) <= voxel  # ours lies on Open3D's surface
    # Open3D's lies on ours where ours has one: ~83 % of its points (it also keeps crossings of
    # the grazing views' bands at the sphere's lower rim, where ours drops jumps over `trunc`:
    # those are on the sphere too, checked below)
    assert np.mean(to_ours <= voxel) >= 0.75 and np.median(to_ours) <= voxel / 2
    for cloud in (ours, theirs):
        assert np.percentile(np.abs(np.linalg.norm(cloud - CENTRE, axis=1) - RADIUS), 99) <= voxel
