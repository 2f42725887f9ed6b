"""Deprojection, transforms and D435 intrinsics against NumPy formulas."""

import math

import jax
import numpy as np
import pytest

import jaxzms
from jaxzms.kernels.camera import D435_RESOLUTIONS
from tolerances import (
    DEPROJECT_ATOL,
    DEPROJECT_RTOL,
    FLOAT32_RTOL,
    FLOAT32_ULP_ATOL,
    FOV_DEG_ATOL,
    TRANSFORM_ATOL,
)


def _random_pose(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = q, rng.uniform(-1, 1, 3)
    return pose


def test_deproject_matches_pinhole_formula(rng):
    k = jaxzms.Intrinsics(fx=400.0, fy=410.0, cx=150.3, cy=98.7, width=320, height=200)
    depth = rng.uniform(0.1, 12, (200, 320)).astype(np.float32)
    depth[5, 7] = 0
    depth[9, 9] = np.nan
    pts, valid = jax.device_get(jaxzms.deproject_depth(depth, k))
    v, u = np.mgrid[0:200, 0:320]
    z = depth.astype(np.float64)
    ref = np.stack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z], -1).reshape(-1, 3)
    with np.errstate(invalid="ignore"):
        ref_valid = (np.isfinite(z) & (z >= 0.2) & (z <= 10.0) & (z > 0)).ravel()
    np.testing.assert_array_equal(valid, ref_valid)
    np.testing.assert_allclose(pts[valid], ref[valid], rtol=DEPROJECT_RTOL, atol=DEPROJECT_ATOL)
    assert (pts[~valid] == 0).all()  # never NaN, never used: masked


def test_depth_scale_and_uint16_millimetres():
    k = jaxzms.Intrinsics.d435(424, 240)
    mm = np.full((240, 424), 750, np.uint16)
    mm[0, 0] = 0
    pts, valid = jaxzms.deproject_depth(mm, k, depth_scale=0.001, depth_min=0.5)
    assert not bool(valid[0]) and bool(valid[1])
    np.testing.assert_allclose(np.asarray(pts)[1:, 2], 0.75, rtol=FLOAT32_RTOL)


def test_bad_depth_shape_and_range():
    k = jaxzms.Intrinsics.d435(640, 480)
    with pytest.raises(ValueError, match=r"depth must have shape \(\.\.\., 480, 640\)"):
        jaxzms.deproject_depth(np.zeros((480, 641)), k)
    with pytest.raises(ValueError, match="depth_scale"):
        jaxzms.deproject_depth(np.zeros((480, 640)), k, depth_scale=0)
    with pytest.raises(ValueError, match="(width, height)"):
        jaxzms.Intrinsics.d435(640, 360)


@pytest.mark.parametrize("res", D435_RESOLUTIONS)
def test_d435_presets(res):
    k = jaxzms.Intrinsics.d435(*res)
    h, v = k.fov_deg
    assert abs(v - 58.0) < FOV_DEG_ATOL and k.fx == k.fy
    if res[0] / res[1] > 1.7:  # 16:9 modes: about 87-90 degrees wide
        assert 86 < h < 91


def test_transform_matches_numpy_and_broadcasts(rng):
    pts = rng.uniform(-1, 1, (5, 100, 3)).astype(np.float32)
    poses = np.stack([_random_pose(rng) for _ in range(5)])
    out = np.asarray(jaxzms.transform_points(pts, poses[:, None].squeeze(1)))
    ref = np.einsum("bij,bnj->bni", poses[:, :3, :3], pts) + poses[:, None, :3, 3]
    np.testing.assert_allclose(out, ref, atol=TRANSFORM_ATOL)
    one = np.asarray(jaxzms.transform_points(pts[0], poses[0]))
    np.testing.assert_allclose(one, ref[0], atol=TRANSFORM_ATOL)
    with pytest.raises(ValueError, match="pose must have shape"):
        jaxzms.transform_points(pts[0], np.eye(3))


def test_deproject_vmaps_over_views(rng):
    k = jaxzms.Intrinsics.d435(424, 240)
    depth = rng.uniform(0.3, 2, (6, 240, 424)).astype(np.float32)
    pts, valid = jax.jit(jax.vmap(lambda d: jaxzms.deproject_depth(d, k)))(depth)
    one, _ = jaxzms.deproject_depth(depth[3], k)
    np.testing.assert_allclose(np.asarray(pts[3]), np.asarray(one), rtol=FLOAT32_RTOL)
    assert pts.shape == (6, 240 * 424, 3) and bool(valid.all())
    # A pixel's ray through the principal point is the optical axis.
    c = jaxzms.Intrinsics(100.0, 100.0, 10.0, 5.0, 21, 11)
    p, _ = jaxzms.deproject_depth(np.ones((11, 21)), c)
    np.testing.assert_allclose(np.asarray(p).reshape(11, 21, 3)[5, 10], [0, 0, 1], atol=FLOAT32_ULP_ATOL)
    assert math.isclose(c.matrix()[0, 2], 10.0)
