"""voxel_down_sample and crop_box against a NumPy dict voxel grid and PCL's pcl_voxel_grid; the
tests taking `backend` run both groupings (XLA, and the Warp kernels where warp-lang is
installed: GPU, or Warp's CPU backend)."""

import shutil
import subprocess

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxzms
from jaxzms import io
from jaxzms.kernels import voxel, warp_walk
from oracles import voxel_grid_dict
from tolerances import CENTROID_ATOL, CENTROID_REPEAT_ATOL, FEATURE_MEAN_ATOL, PCL_CENTROID_ATOL

_JITS = {}


def vox_jit(*args, **kwargs):
    """`voxel_down_sample` jitted once per grouping backend (the choice is made at trace time)."""
    backend = voxel.voxel_backend()
    if backend not in _JITS:
        _JITS[backend] = jax.jit(jaxzms.voxel_down_sample, static_argnames="max_voxels")
    fn = _JITS[backend]
    return fn(*args, **kwargs)


@pytest.fixture(params=["xla", pytest.param("warp", marks=pytest.mark.skipif(
    not warp_walk.available(), reason="warp-lang not installed"))])
def backend(request, monkeypatch):
    monkeypatch.setenv(voxel.VOXEL_ENV, request.param)
    assert voxel.voxel_backend() == request.param
    return request.param


def _keyed(centroids, leaf):
    """{voxel key: centroid}: a centroid lies inside its own voxel, so its key names it."""
    inv = np.float32(1.0) / np.float32(leaf)
    return dict(zip(map(tuple, np.floor(centroids * inv).astype(np.int64)), centroids))


def _as_dict(res, points, leaf):
    res = jax.device_get(res)
    out = res.points[: int(res.count)]
    assert res.valid[: int(res.count)].all() and not res.valid[int(res.count):].any()
    return out, _keyed(out, leaf)


def _assert_matches_oracle(points, leaf, res):
    ref = voxel_grid_dict(points, leaf)
    out, ours = _as_dict(res, points, leaf)
    assert int(res.count) == len(ref) and not bool(res.overflow)
    # Voxel by voxel: a centroid lies inside its own voxel, so its key names the voxel.
    assert ours.keys() == ref.keys()
    keys = list(ref)
    np.testing.assert_allclose(np.array([ours[k] for k in keys]), np.array([ref[k] for k in keys]),
                               atol=CENTROID_ATOL, rtol=0)


@pytest.mark.parametrize("leaf", [0.0005, 0.001, 0.003, 0.007])
def test_matches_dict_oracle_on_fresh_clouds(rng, backend, leaf):
    pts = np.concatenate([rng.uniform([-1, -1, 0], [1, 1, 1], (4000, 3)), rng.normal(0.3, 0.004, (4000, 3))])
    pts = pts.astype(np.float32)
    _assert_matches_oracle(pts, leaf, vox_jit(pts, leaf))


def test_half_millimetre_over_two_metres_has_no_overflow_or_merge(rng, backend):
    # 4000^3 voxels: a linear index overflows int32 (Open3D raises, PCL warns); ours is exact.
    pts = rng.uniform(-1.0, 1.0, (30000, 3)).astype(np.float32)
    pts[:10] = [[-1, -1, -1], [1, 1, 1], [-1, 1, -1], [1, -1, 1], [0, 0, 0], [0.0002, 0, 0],
                [0.0006, 0, 0], [-0.0001, 0, 0], [1, 1, -1], [-1, -1, 1]]
    res = vox_jit(pts, 0.0005)
    _assert_matches_oracle(pts, 0.0005, res)


@pytest.mark.skipif(shutil.which("pcl_voxel_grid") is None, reason="PCL's pcl-tools not installed")
def test_matches_pcl_voxel_grid_point_for_point(rng, tmp_path):
    pts = np.concatenate([rng.uniform(0, 0.3, (20000, 3)), rng.normal(0.15, 0.01, (20000, 3))])
    pts = pts.astype(np.float32)
    leaf = float(rng.uniform(0.001, 0.005))
    io.write_pcd(tmp_path / "in.pcd", pts)
    subprocess.run(["pcl_voxel_grid", str(tmp_path / "in.pcd"), str(tmp_path / "out.pcd"),
                    "-leaf", f"{leaf},{leaf},{leaf}"], check=True, capture_output=True)
    pcl = io.read_pcd(tmp_path / "out.pcd")  # binary_compressed, as PCL writes it
    res = jax.device_get(vox_jit(pts, leaf))
    _, ours = _as_dict(res, pts, leaf)
    theirs = _keyed(pcl, leaf)
    assert len(theirs) == len(pcl) == len(ours) and ours.keys() == theirs.keys()
    keys = list(ours)
    np.testing.assert_allclose(np.array([ours[k] for k in keys]), np.array([theirs[k] for k in keys]),
                               atol=PCL_CENTROID_ATOL, rtol=0)


def test_nan_inf_and_mask_are_ignored(rng, backend):
    pts = rng.uniform(0, 0.1, (3000, 3)).astype(np.float32)
    bad = pts.copy()
    bad[::5] = np.nan
    bad[1::9, 2] = -np.inf
    mask = rng.random(3000) > 0.3
    res = vox_jit(bad, 0.01, valid=mask)
    use = mask & np.all(np.isfinite(bad), axis=1)
    _assert_matches_oracle(bad[use], 0.01, res)
    assert np.all(np.isfinite(np.asarray(res.points)))


def test_empty_and_all_invalid():
    res = jaxzms.voxel_down_sample(np.zeros((0, 3), np.float32), 0.01)
    assert int(res.count) == 0 and res.points.shape == (0, 3)
    res = jaxzms.voxel_down_sample(np.full((4, 3), np.nan, np.float32), 0.01)
    assert int(res.count) == 0 and not bool(res.overflow) and not np.asarray(res.valid).any()


def test_capacity_overflow_is_flagged_not_silent(rng, backend):
    pts = rng.uniform(0, 1, (1000, 3)).astype(np.float32)
    res = vox_jit(pts, 0.01, max_voxels=100)
    occupied = len(voxel_grid_dict(pts, 0.01))  # ~1000: two points may share a voxel
    assert bool(res.overflow) and int(res.count) == occupied and res.points.shape == (100, 3)
    full = vox_jit(pts, 0.01)
    # The rows kept are the first 100 voxels of the full answer, in the same order.
    np.testing.assert_array_equal(np.asarray(res.points), np.asarray(full.points)[:100])


def test_far_points_flag_overflow(backend):
    pts = np.array([[0, 0, 0], [1e9, 0, 0]], np.float32)
    res = vox_jit(pts, 1e-3)
    assert bool(res.overflow) and int(res.count) == 1


def test_deterministic_first_appearance_order(rng, backend):
    pts = rng.uniform(0, 0.05, (2000, 3)).astype(np.float32)
    a, b = vox_jit(pts, 0.01), vox_jit(pts, 0.01)
    # Same rows in the same order; on a GPU the centroid sums (atomic adds) may differ in
    # their last bit between runs.
    np.testing.assert_array_equal(np.asarray(a.valid), np.asarray(b.valid))
    np.testing.assert_allclose(np.asarray(a.points), np.asarray(b.points), rtol=0, atol=CENTROID_REPEAT_ATOL)
    inv = np.float32(1) / np.float32(0.01)
    keys = [tuple(k) for k in np.floor(pts * inv).astype(np.int64)]
    first = list(dict.fromkeys(keys))  # voxels in order of their first point
    out_keys = [tuple(k) for k in np.floor(np.asarray(a.points)[: int(a.count)] * inv).astype(np.int64)]
    assert out_keys == first


@pytest.mark.parametrize("leaf, match", [(0.0, "voxel_size must be finite and > 0, got 0.0"),
                                         (-1e-3, "voxel_size"), (float("inf"), "voxel_size")])
def test_bad_leaf_raises(leaf, match):
    with pytest.raises(ValueError, match=match):
        jaxzms.voxel_down_sample(np.zeros((3, 3), np.float32), leaf)


def test_bad_points_raise():
    with pytest.raises(ValueError, match=r"points must have shape \(N, 3\)"):
        jaxzms.voxel_down_sample(np.zeros((3, 4), np.float32), 0.01)
    with pytest.raises(ValueError, match="max_voxels"):
        jaxzms.voxel_down_sample(np.zeros((3, 3), np.float32), 0.01, max_voxels=0)


def test_vmap_over_leaf_sizes_and_views_equals_loop(rng, backend):
    views = rng.uniform(0, 0.2, (4, 2500, 3)).astype(np.float32)
    leaves = jnp.array([0.002, 0.005, 0.01, 0.02], jnp.float32)
    batched = jax.device_get(jax.jit(jax.vmap(jaxzms.voxel_down_sample))(views, leaves))
    for b in range(4):
        one = jax.device_get(vox_jit(views[b], float(leaves[b])))
        assert int(batched.count[b]) == int(one.count)
        np.testing.assert_array_equal(batched.valid[b], one.valid)
        # Bitwise on CPU; a few ulps on a GPU, whose centroid sums are atomic adds.
        np.testing.assert_allclose(batched.points[b], one.points, rtol=0, atol=CENTROID_REPEAT_ATOL)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), leaf=st.floats(0.002, 0.05))
def test_set_is_permutation_invariant_and_idempotent(seed, leaf):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-0.1, 0.1, (512, 3)).astype(np.float32)
    a = jax.device_get(vox_jit(pts, leaf))
    b = jax.device_get(vox_jit(pts[rng.permutation(512)], leaf))
    sa = a.points[: int(a.count)]
    sb = b.points[: int(b.count)]
    # Same voxels; centroids equal up to float32 summation order.
    ka, kb = _keyed(sa, leaf), _keyed(sb, leaf)
    assert ka.keys() == kb.keys()
    np.testing.assert_allclose(np.array([ka[k] for k in ka]), np.array([kb[k] for k in ka]),
                               atol=CENTROID_ATOL)
    # Idempotent: a centroid lies inside its voxel, so voxelising again changes nothing
    # (up to centroids within float32 rounding of a voxel face).
    c = jax.device_get(vox_jit(np.pad(sa, ((0, 512 - len(sa)), (0, 0))), leaf,
                               valid=np.arange(512) < len(sa)))
    sc = c.points[: int(c.count)]
    assert abs(len(sc) - len(sa)) <= max(1, len(sa) // 200)
    kc = _keyed(sc, leaf)
    for k in kc.keys() & ka.keys():
        np.testing.assert_allclose(kc[k], ka[k], atol=CENTROID_ATOL)


def test_crop_box_is_pass_through(rng):
    pts = rng.uniform(-1, 2, (5000, 3)).astype(np.float32)
    pts[::13] = np.nan
    lower, upper = np.array([0.09, -np.inf, 0.002]), np.array([1.5, np.inf, 1.0])
    keep = np.asarray(jaxzms.crop_box(pts, None, lower, upper))
    with np.errstate(invalid="ignore"):
        ref = np.all((pts >= lower) & (pts <= upper), axis=1)
    np.testing.assert_array_equal(keep, ref)
    mask = rng.random(5000) > 0.5
    np.testing.assert_array_equal(np.asarray(jaxzms.crop_box(pts, mask, lower, upper)), ref & mask)
    batched = jax.vmap(lambda p: jaxzms.crop_box(p, None, lower, upper))(np.stack([pts, pts]))
    np.testing.assert_array_equal(np.asarray(batched[1]), ref)


def test_inverse_map_reproduces_centroids_and_features_average_as_pcl(rng):
    n = 3000
    pts = rng.uniform(-0.05, 0.05, (n, 3)).astype(np.float32) + rng.uniform(-1, 1, 3).astype(np.float32)
    pts[:5] = np.nan
    valid = rng.random(n) > 0.1
    feats = rng.normal(size=(n, 4)).astype(np.float32)
    res = jax.device_get(vox_jit(pts, 0.01, valid=valid, features=feats))
    m = int(res.count)
    use = valid & np.all(np.isfinite(pts), 1)
    assert np.all(res.index[~use] == -1) and np.all((res.index[use] >= 0) & (res.index[use] < m))
    counts = np.bincount(res.index[use], minlength=m)
    mean = np.zeros((m, 3))
    np.add.at(mean, res.index[use], pts[use])
    np.testing.assert_allclose(mean / counts[:, None], res.points[:m], atol=CENTROID_ATOL)
    # features against the dict oracle: voxel key -> mean of the points' features
    keys = np.floor(pts[use] * (np.float32(1) / np.float32(0.01))).astype(np.int64)
    groups = {}
    for key, f in zip(map(tuple, keys), feats[use].astype(np.float64)):
        groups.setdefault(key, []).append(f)
    row_key = {int(r): tuple(k) for r, k in zip(res.index[use], keys)}
    assert len(set(row_key.values())) == m == len(groups)  # one voxel per row, every voxel a row
    assert all(row_key[int(r)] == tuple(k) for r, k in zip(res.index[use], keys))
    want = np.array([np.mean(groups[row_key[r]], 0) for r in range(m)])
    np.testing.assert_allclose(res.features[:m], want, atol=FEATURE_MEAN_ATOL)
    cents, means, index = jaxzms.voxel(pts, 0.01, valid=valid, features=feats, return_index=True)
    np.testing.assert_array_equal(index, res.index)
    np.testing.assert_allclose(means, res.features[:m], atol=FEATURE_MEAN_ATOL)
    assert cents.shape == (m, 3)


def test_inverse_map_is_minus_one_past_the_capacity(rng):
    pts = rng.uniform(0, 1, (500, 3)).astype(np.float32)
    res = jax.device_get(vox_jit(pts, 0.01, max_voxels=100))
    assert res.flags & jaxzms.Overflow.VOXELS_FULL and not res.exact
    kept = res.index[res.index >= 0]
    assert set(np.unique(res.index)) <= set(range(-1, 100)) and np.unique(kept).size == 100
    assert np.sum(res.index == -1) > 0  # the points of the voxels past the capacity
