"""Bench registration (kernels.bench) against NumPy: the trimmed plane fit against a NumPy loop
of the same bands (np.linalg.lstsq), synthetic planes of known tilt and height recovered under
noise and an object standing on them, the correction against a NumPy axis-angle rotation, and
the ray-cast sphere on its bench (test_tsdf): ideal views keep their poses within float32, views
whose poses were tilted and lifted get them back."""

import jax
import numpy as np
import pytest
from test_tsdf import CENTRE, K_SPHERE, RADIUS, sphere_views

from jaxzms.kernels import bench

FIT_SLOPE_TOL = 2e-4
"""Slope of a 0.3 x 0.3 m plane fitted to ~2e4 points with 0.5 mm noise: standard error
~sigma / (sqrt(N) * 0.09 m) ~ 4e-5; 2e-4 is 5 of them."""
FIT_HEIGHT_TOL = 5e-5
"""Height at the centre, metres: sigma / sqrt(N) ~ 4e-6 per point of noise, plus float32 sums."""
ORACLE_ATOL = 1e-5
"""Kernel vs the NumPy loop (float64 lstsq) on the same points: float32 moments of ~2e4 points."""
IDEAL_POSE_ATOL = 2e-6
"""An ideal view's pose after the correction: the fit of an exact plane z = 0 leaves float32
residues (~1e-7 slopes), a rotation of ~1e-7 rad about a pivot ~0.3 m away: ~3e-8 m; 2e-6
bounds every entry of the 4x4."""
RECOVER_ROT_TOL, RECOVER_POS_TOL = 2e-4, 2e-4
"""A tilted and lifted view's recovered pose (rad of the camera's z axis; metres of its centre):
the exact bench of the ray cast, limited by the pixels' float32 deprojection and the pivot
(the correction turns about the reported centre, the error turned about the true one)."""


def plane_points(rng, a, b, c, n=20000, noise=0.0005, outliers=3000):
    """Points on z = a x + b y + c over the bench region, with Gaussian noise, and an object:
    `outliers` points on a box standing on the plane (3 cm wide, 4 cm tall)."""
    xy = rng.uniform([0.25, -0.15], [0.55, 0.15], (n, 2))
    z = a * xy[:, 0] + b * xy[:, 1] + c + rng.normal(0, noise, n)
    box = rng.uniform([0.385, -0.015, 0.0], [0.415, 0.015, 0.04], (outliers, 3))
    box[:, 2] += a * box[:, 0] + b * box[:, 1] + c
    return np.concatenate([np.column_stack([xy, z]), box]).astype(np.float32)


def oracle_fit(points, bands):
    """The same trimmed fit in float64 NumPy: lstsq of z on (x, y, 1) over each band."""
    p = points.astype(np.float64)
    coeffs = np.zeros(3)
    for band in bands:
        keep = np.abs(p[:, 2] - (p[:, 0] * coeffs[0] + p[:, 1] * coeffs[1] + coeffs[2])) <= band
        a = np.column_stack([p[keep, 0], p[keep, 1], np.ones(keep.sum())])
        coeffs = np.linalg.lstsq(a, p[keep, 2], rcond=None)[0]
    return coeffs, int(keep.sum())


@pytest.mark.parametrize("tilt_deg, height", [(0.0, 0.0), (0.3, 0.002), (0.8, -0.004)])
def test_fit_recovers_a_tilted_offset_plane_under_an_object(rng, tilt_deg, height):
    azimuth = rng.uniform(0, 2 * np.pi)
    slope = np.tan(np.radians(tilt_deg))
    a, b = slope * np.cos(azimuth), slope * np.sin(azimuth)
    c = height - a * 0.4  # the plane passes `height` at (0.4, 0)
    pts = plane_points(rng, a, b, c)
    valid = np.ones(len(pts), bool)
    valid[:50] = False
    pts[:50] = [0.4, 0.0, 0.0005]  # masked rows must not count
    fit = jax.jit(lambda p, v: bench.fit_bench_plane(p, v))(pts, valid)
    ref, count = oracle_fit(pts[valid], bench.DEFAULT_BANDS)
    assert bool(fit.ok) and abs(int(fit.count) - count) <= 2  # a point on a band's edge may differ
    np.testing.assert_allclose(np.asarray(fit.coeffs), ref, atol=ORACLE_ATOL)
    got = np.asarray(fit.coeffs, np.float64)
    np.testing.assert_allclose(got[:2], [a, b], atol=FIT_SLOPE_TOL)
    assert abs(got[0] * 0.4 + got[2] - height) <= FIT_HEIGHT_TOL


def test_too_few_points_is_no_fit():
    pts = np.array([[0.4, 0.0, 0.001], [0.5, 0.1, 0.0], [0.3, -0.1, 0.0]], np.float32)
    fit = bench.fit_bench_plane(pts, np.ones(3, bool), min_points=10)
    assert not bool(fit.ok) and np.all(np.asarray(fit.coeffs) == 0)


def axis_angle(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def test_correction_takes_the_plane_to_z0_without_yaw(rng):
    a, b, c = rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01), rng.uniform(-0.005, 0.005)
    pivot = rng.uniform([0.2, -0.2, 0.3], [0.6, 0.2, 0.6])
    fix = np.asarray(bench.bench_correction(np.array([a, b, c], np.float32), pivot.astype(np.float32)),
                     np.float64)
    n = np.array([-a, -b, 1.0]) / np.sqrt(1 + a * a + b * b)
    axis = np.cross(n, [0, 0, 1])
    rot = axis_angle(axis, np.arccos(n[2]))  # the NumPy smallest rotation n -> +z
    np.testing.assert_allclose(fix[:3, :3], rot, atol=1e-6)
    xy = rng.uniform(-0.3, 0.3, (100, 2)) + [0.4, 0]
    on_plane = np.column_stack([xy, a * xy[:, 0] + b * xy[:, 1] + c])
    moved = on_plane @ fix[:3, :3].T + fix[:3, 3]
    np.testing.assert_allclose(moved[:, 2], 0.0, atol=1e-6)
    pivot_moved = fix[:3, :3] @ pivot + fix[:3, 3]
    np.testing.assert_allclose(pivot_moved[:2], pivot[:2], atol=1e-6)  # no x, y shift of the pivot


def test_ideal_views_keep_their_poses(rng):
    depth, poses = sphere_views(rng)
    fixed, planes = jax.jit(lambda d, p: bench.align_to_bench(d, p, K_SPHERE, min_points=200))(depth, poses)
    assert np.asarray(planes.ok).all()
    np.testing.assert_allclose(np.asarray(fixed), poses.astype(np.float32), atol=IDEAL_POSE_ATOL)


def tilt_and_lift(rng, poses, lift=(-0.003, 0.003)):
    """Each pose tilted about its centre by 0.1-0.6 deg (a horizontal axis) and lifted."""
    reported = []
    for pose in poses:
        axis = np.append(rng.normal(size=2), 0.0)
        rot = axis_angle(axis, np.radians(rng.uniform(0.1, 0.6)))
        err = np.eye(4)
        err[:3, :3] = rot
        err[:3, 3] = pose[:3, 3] - rot @ pose[:3, 3] + [0, 0, rng.uniform(*lift)]
        reported.append(err @ pose)
    return np.stack(reported)


def test_tilted_lifted_views_are_registered_back(rng):
    depth, poses = sphere_views(rng)  # rendered from the true poses
    reported = tilt_and_lift(rng, poses)
    align = jax.jit(lambda d, p: bench.align_to_bench(d, p, K_SPHERE, min_points=200))
    fixed, planes = align(depth, reported)
    fixed = np.asarray(fixed, np.float64)
    assert np.asarray(planes.ok).all()
    for got, true, rep in zip(fixed, poses, reported):
        # Tilt: how far the base's z axis, seen from the camera (row 2), moved (arccos of a
        # cosine near 1 cannot resolve float32's 1e-4 rad).
        assert np.linalg.norm(rep[2, :3] - true[2, :3]) > np.radians(0.09)  # something to correct
        assert np.linalg.norm(got[2, :3] - true[2, :3]) <= RECOVER_ROT_TOL
        np.testing.assert_allclose(got[:3, :3], true[:3, :3], atol=RECOVER_ROT_TOL)
        np.testing.assert_allclose(got[:3, 3], true[:3, 3], atol=RECOVER_POS_TOL)


def test_a_view_without_bench_keeps_its_pose(rng):
    depth, poses = sphere_views(rng, n=2)
    depth[1] = 0.0  # no returns at all
    fixed, planes = bench.align_to_bench(depth, poses, K_SPHERE, min_points=200)
    assert bool(planes.ok[0]) and not bool(planes.ok[1])
    np.testing.assert_array_equal(np.asarray(fixed[1]), poses[1].astype(np.float32))


def test_fused_cloud_loses_the_lifted_bench_with_bench_align(rng):
    """`TsdfConfig.bench_align` on the scan pipeline: views lifted 2-4 mm leave the fused bench
    above the 2 mm z crop (hundreds of points under the sphere's bottom at z = 2 cm); registered
    to the bench first, none are left and the sphere is back on its radius."""
    from jaxzms.cloud import pipeline

    depth, poses = sphere_views(rng)
    reported = tilt_and_lift(rng, poses, lift=(0.002, 0.004))
    box = dict(voxel=0.002, trunc=0.006, box_lower=tuple(CENTRE - [0.045, 0.045, 0.06]),
               box_upper=tuple(CENTRE + 0.045), max_points=1 << 15)
    low, rms = {}, {}
    for align in (False, True):
        config = pipeline.CloudConfig(intrinsics=K_SPHERE, fusion="tsdf",
                                      tsdf=pipeline.TsdfConfig(**box, bench_align=align))
        res, _ = pipeline.run_scan_clouds(depth[None], reported[None], 0.001, 0.004, config)
        p = res.points[0][: int(res.count[0])]
        low[align] = int((p[:, 2] < 0.01).sum())
        sphere = p[p[:, 2] >= 0.01]
        rms[align] = np.sqrt(np.mean((np.linalg.norm(sphere - CENTRE, axis=1) - RADIUS) ** 2))
    assert low[False] > 100 and low[True] == 0, low
    assert rms[True] < 0.5 * 0.002 and rms[True] < rms[False], rms  # within a quarter voxel
    assert pipeline.TsdfConfig().bench_align and not pipeline.CloudConfig().fuses  # exact depth: no fusion
    with pytest.raises(ValueError, match="bench_bands"):
        pipeline.TsdfConfig(bench_bands=(0.01, 0.0))
