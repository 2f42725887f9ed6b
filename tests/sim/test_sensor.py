"""The D435 sensor model (`jaxzms.sim.sensor`), each effect against an independent NumPy oracle
on fresh random inputs (the `rng` fixture), and the analytic stereo-shadow width."""

import functools
import math
import typing

import jax
import numpy as np
import pytest
from scipy import stats
from scipy.spatial.transform import Rotation

from jaxzms.kernels.camera import Intrinsics
from jaxzms.sim import sensor
from jaxzms.sim.sensor import SENSORS, SensorConfig, sense, sensor_by_name

# The tolerances of this module (kept here: they name this model's own statistics).
SIGMAS = 5.0
"""Statistical tests pass within this many standard errors: a false alarm about once in 3.5
million runs per check."""

SHADOW_TIE_RTOL = 1e-4
"""Relative depth margin |z_surface - z_ray| / z_ray within which the float64 ray test and the
kernel's float32 column arithmetic may disagree (float32 columns carry ~1e-5 px of rounding on
disparities of ~100 px, ~1e-7 relative): such pixels are skipped."""

QUANT_TIE_RTOL = 1e-6
"""|x - (k + 1/2)| <= QUANT_TIE_RTOL * x, x = z / unit (or d / step): float32 (the kernel's
quotient, and the unit rounded to float32) and float64 may round such an x to different counts."""

FLOAT32_RTOL = 1e-6
"""One float32 evaluation against another (jit vs eager, vmap vs a loop) or float64."""

POSE_ORTHO_ATOL = 1e-5
"""R^T R = I of a float32 pose times a float32 error rotation."""


def _depth_image(rng, h, w, *, rects, holes=0.02):
    """(h, w) float32: a slanted plane 0.5-1.5 m away, `rects` random rectangles in front of it
    (0.2-1.0 m), `holes` of the pixels without depth (0, one NaN, one inf)."""
    v, u = np.mgrid[0:h, 0:w]
    depth = rng.uniform(0.6, 1.2) + rng.uniform(-2e-3, 2e-3) * u + rng.uniform(-2e-3, 2e-3) * v
    for _ in range(rects):
        r0, c0 = rng.integers(0, h - 2), rng.integers(0, w - 2)
        r1, c1 = rng.integers(r0 + 1, h + 1), rng.integers(c0 + 1, w + 1)
        depth[r0:r1, c0:c1] = np.minimum(depth[r0:r1, c0:c1], rng.uniform(0.2, 1.0))
    depth[rng.random((h, w)) < holes] = 0.0
    depth.flat[rng.integers(depth.size)] = np.nan
    depth.flat[rng.integers(depth.size)] = np.inf
    return depth.astype(np.float32)


def shadow_oracle(depth, fx, cx, offset):
    """Brute-force ray test in 3D, float64: (shadowed, ambiguous) (H, W) bool.

    For every pixel with depth, the segment from its surface point P to the imager at
    (offset, 0, 0) is intersected with the plane of every other column u' of its row (the
    segment stays in the row's plane through the optical centre); the pixel is shadowed when at
    some crossing 0 < t < 1 the image's depth at u' is nearer than the segment's point there.
    """
    h, w = depth.shape
    valid = np.isfinite(depth) & (depth > 0)
    cols = np.arange(w, dtype=np.float64)
    slope = (cols - cx) / fx  # X / Z of each column's plane
    shadowed, ambiguous = np.zeros((h, w), bool), np.zeros((h, w), bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for v in range(h):
            for u in np.flatnonzero(valid[v]):
                z = float(depth[v, u])
                x = (u - cx) * z / fx
                t = (slope * z - x) / (offset - x + slope * z)  # X(t) / Z(t) = slope
                crosses = (t > 0) & (t < 1) & (cols != u) & valid[v]
                ray_z = z * (1 - t)
                margin = (depth[v].astype(np.float64) - ray_z) / ray_z
                shadowed[v, u] = np.any(crosses & (margin < -SHADOW_TIE_RTOL))
                ambiguous[v, u] = np.any(crosses & (np.abs(margin) <= SHADOW_TIE_RTOL))
    return shadowed, ambiguous


def _only(**fields) -> SensorConfig:
    return SensorConfig(**fields)


@functools.cache
def _jit_sense(intrinsics, config):
    return jax.jit(functools.partial(sense, intrinsics=intrinsics, config=config))


def _poses(rng, shape):
    poses = np.zeros(shape + (4, 4))
    poses[..., :3, :3] = Rotation.random(int(np.prod(shape)), random_state=rng).as_matrix().reshape(
        shape + (3, 3))
    poses[..., :3, 3] = rng.uniform(-1, 1, shape + (3,))
    poses[..., 3, 3] = 1
    return poses.astype(np.float32)


def test_presets_names_and_validation():
    assert set(SENSORS) == {"ideal", "d435"} == set(typing.get_args(sensor.SensorName))
    assert SensorConfig() == SensorConfig.ideal()
    assert sensor_by_name("d435") == SensorConfig.d435() and sensor_by_name("ideal").is_ideal
    with pytest.raises(ValueError, match="unknown sensor 'kinect'"):
        sensor_by_name("kinect")
    d435 = SensorConfig.d435()
    assert d435.name == "d435" and SensorConfig(dropout=0.1).name == "custom"
    on = {f: v for f, v in d435.to_json().items() if f not in ("name", "baseline", "flying_jump")}
    assert {f for f, v in on.items() if not v} == {"disparity_step_px"}  # off by choice (docstring)
    assert d435.disparity_noise_px == 0.08 and d435.baseline == 0.05 and d435.depth_unit == 0.001
    assert d435.pose_sigma == 0.0015 and d435.pose_sigma_rad == pytest.approx(math.radians(0.3))
    assert hash(d435) == hash(SensorConfig.d435())  # static under jit
    for bad in ({"dropout": 1.5}, {"flying_prob": -0.1}, {"disparity_noise_px": float("nan")},
                {"baseline": 0.0}, {"pose_sigma": -1e-3}):
        with pytest.raises(ValueError):
            SensorConfig(**bad)


def test_ideal_preset_returns_its_inputs_bit_for_bit(rng):
    k = Intrinsics(40.0, 40.0, 15.5, 11.5, 32, 24)
    depth = np.stack([_depth_image(rng, 24, 32, rects=4) for _ in range(3)])
    poses = _poses(rng, (3,))
    for fn in (functools.partial(sense, intrinsics=k, config=SensorConfig.ideal()),
               _jit_sense(k, SensorConfig.ideal())):
        reading = fn(depth, poses, key=jax.random.PRNGKey(int(rng.integers(2**31))))
        assert np.asarray(reading.depth).tobytes() == depth.tobytes()  # NaN, inf and 0 included
        assert np.asarray(reading.poses).tobytes() == poses.tobytes()
        assert not any(np.asarray(m).any() for m in reading[2:])


def test_disparity_noise_std_is_the_stereo_model(rng):
    fx, baseline, sigma_d = rng.uniform(300, 700), rng.uniform(0.03, 0.1), rng.uniform(0.04, 0.2)
    k = Intrinsics(fx, fx, 31.5, 31.5, 64, 64)
    z = rng.uniform(0.2, 3.0, 8).astype(np.float32)
    depth = np.repeat(z, 64 * 64 * 4).reshape(8, 4, 64, 64)
    depth[:, :, 0, :3] = 0.0  # no depth stays no depth
    config = _only(disparity_noise_px=sigma_d, baseline=baseline)
    out = np.asarray(_jit_sense(k, config)(depth, np.zeros((8, 4, 4, 4), np.float32),
                                           key=jax.random.PRNGKey(int(rng.integers(2**31)))).depth)
    assert (out[:, :, 0, :3] == 0).all()
    for i, zi in enumerate(z.astype(np.float64)):
        x = out[i].reshape(-1)[out[i].reshape(-1) > 0] - zi
        n, sigma = len(x), zi**2 * sigma_d / (fx * baseline)
        chi2 = np.sum(x**2) / sigma**2  # the mean is known (0): chi-square with n dof
        assert stats.chi2.ppf(1e-7, n) < chi2 < stats.chi2.ppf(1 - 1e-7, n), (zi, np.std(x), sigma)
        assert abs(x.mean()) < SIGMAS * sigma / math.sqrt(n)


def test_depth_quantisation_is_exact(rng):
    unit = float(rng.choice([0.001, 0.0001, 0.00025, 0.002]))
    depth = rng.uniform(0.05, 5.0, (4, 40, 50)).astype(np.float32)
    depth[0, 0, :4] = [0.0, np.nan, np.inf, unit * 0.4]  # no depth, and one that rounds to 0
    depth[0, 1, :2] = [np.float32(unit * 65535.4), np.float32(unit * 65535.6)]  # 16 bits and past
    out = np.asarray(sensor.quantize_depth(depth, unit=unit))
    f = np.nan_to_num(depth.astype(np.float64), nan=0.0, posinf=0.0) / unit
    tie = np.abs(f - np.floor(f) - 0.5) <= QUANT_TIE_RTOL * f
    counts = np.rint(f)
    want = np.where(counts <= sensor.DEPTH_COUNTS_MAX, np.float32(unit) * counts.astype(np.float32), 0)
    np.testing.assert_array_equal(out[~tie], want[~tie].astype(np.float32))
    assert out[0, 0, :4].tolist() == [0, 0, 0, 0] and out[0, 1, 1] == 0 and out[0, 1, 0] > 0


def test_disparity_quantisation_rounds_the_disparity(rng):
    fx, baseline, step = rng.uniform(300, 700), 0.05, 1 / 32
    depth = rng.uniform(0.2, 4.0, (30, 40)).astype(np.float32)
    depth[0, :2] = [0.0, np.nan]
    out = np.asarray(sensor.quantize_disparity(depth, fx=fx, baseline=baseline, step_px=step))
    d = fx * baseline / depth[1:].astype(np.float64)
    tie = np.abs(d / step - np.floor(d / step) - 0.5) <= QUANT_TIE_RTOL * d / step
    want = fx * baseline / (np.rint(d / step) * step)
    np.testing.assert_allclose(out[1:][~tie], want[~tie], rtol=4 * FLOAT32_RTOL)
    assert out[0, 0] == 0 and np.isnan(out[0, 1])


@pytest.mark.parametrize("scene", ["step", "box", "rectangles"])
def test_stereo_shadow_matches_a_brute_force_ray_test(rng, scene):
    h, w = int(rng.integers(12, 20)), int(rng.integers(40, 64))
    fx, cx = rng.uniform(30, 80), rng.uniform(0.3, 0.7) * w
    if scene == "step":  # near on one side of a random column, far on the other
        depth = np.full((h, w), rng.uniform(0.6, 1.5), np.float32)
        near = slice(int(rng.integers(5, w - 5)), None) if rng.random() < 0.5 else slice(
            None, int(rng.integers(5, w - 5)))
        depth[:, near] = rng.uniform(0.2, 0.5)
    elif scene == "box":
        depth = _depth_image(rng, h, w, rects=1, holes=0.0)
    else:
        depth = _depth_image(rng, h, w, rects=int(rng.integers(3, 8)))
    offset = float(rng.choice([0.05, -0.05, rng.uniform(-0.1, 0.1)]))
    shadow, band = (np.asarray(m) for m in sensor.stereo_shadow(depth, fx, offset))
    want, ambiguous = shadow_oracle(depth, fx, cx, offset)
    assert (shadow == want)[~ambiguous].all(), np.argwhere((shadow != want) & ~ambiguous)[:5]
    # The band: the pixel's column in the second image, u - fx offset / z, is off that image.
    u = np.arange(w)
    col = u - fx * offset / np.where(np.isfinite(depth) & (depth > 0), depth, np.inf)
    valid = np.isfinite(depth) & (depth > 0)
    np.testing.assert_array_equal(band, valid & ((col < -0.5) | (col > w - 0.5)))


def test_shadow_width_of_a_box_before_a_plane_is_f_b_times_inverse_depths(rng):
    """A box at z_near before a plane at z_far: on each of the box's rows the right imager
    (x = +b) misses ceil(f b (1/z_near - 1/z_far)) - 1 plane pixels just LEFT of the box (the
    integers inside the band of that width), and nothing right of it; rows without the box and
    the box itself are not shadowed. The left band is f b / z_far pixels wide."""
    k = Intrinsics.d435(640, 480)
    while True:
        z_far, z_near = rng.uniform(0.5, 1.0), rng.uniform(0.22, 0.45)
        width = k.fx * 0.05 * (1 / z_near - 1 / z_far)
        band = k.fx * 0.05 / z_far - 0.5
        if min(abs(width - round(width)), abs(band - round(band))) > 0.01:
            break
    depth = np.full((k.height, k.width), z_far, np.float32)
    r0, c0 = int(rng.integers(50, 300)), int(rng.integers(200, 450))
    r1, c1 = r0 + int(rng.integers(20, 150)), c0 + int(rng.integers(20, 150))
    depth[r0:r1, c0:c1] = z_near
    shadow, bands = (np.asarray(m) for m in sensor.stereo_shadow(depth, k.fx, 0.05))
    cols = np.flatnonzero(shadow[r0])
    assert cols.tolist() == list(range(c0 - math.ceil(width) + 1, c0))
    assert abs(len(cols) - width) < 1
    assert (shadow[r0:r1] == shadow[r0]).all() and not shadow[:r0].any() and not shadow[r1:].any()
    assert np.flatnonzero(bands[0]).tolist() == list(range(math.ceil(band)))
    # The mirror imager (x = -b) shadows the right side instead.
    mirror = np.asarray(sensor.stereo_shadow(depth, k.fx, -0.05)[0])
    assert np.flatnonzero(mirror[r0]).tolist() == list(range(c1, c1 + math.ceil(width) - 1))


def _jumps(depth):
    """(4, H, W) |z_n - z| to the up, down, left, right neighbour with depth (0 where either
    has none), float64, by explicit slicing."""
    z = np.where(np.isfinite(depth) & (depth > 0), depth.astype(np.float64), 0.0)
    out = np.zeros((4,) + z.shape)
    pairs = [(np.s_[..., 1:, :], np.s_[..., :-1, :]), (np.s_[..., :-1, :], np.s_[..., 1:, :]),
             (np.s_[..., :, 1:], np.s_[..., :, :-1]), (np.s_[..., :, :-1], np.s_[..., :, 1:])]
    nbr = np.zeros((4,) + z.shape)
    for i, (me, other) in enumerate(pairs):
        both = (z[me] > 0) & (z[other] > 0)
        out[i][me] = np.where(both, np.abs(z[other] - z[me]), 0.0)
        nbr[i][me] = z[other]
    return out, nbr


def test_flying_pixels_only_at_discontinuities(rng):
    prob, jump = rng.uniform(0.2, 0.8), rng.uniform(0.005, 0.05)
    depth = np.stack([_depth_image(rng, 48, 64, rects=12) for _ in range(6)])
    out, flies = (np.asarray(a) for a in sensor.flying_pixels(
        depth, jax.random.PRNGKey(int(rng.integers(2**31))), prob=prob, jump=jump))
    jumps, nbr = _jumps(depth)
    candidate = jumps.max(0) > jump
    changed = ~((out == depth) | (np.isnan(out) & np.isnan(depth)))
    assert not (changed & ~candidate).any() and (flies == changed).all()
    far = np.take_along_axis(nbr, jumps.argmax(0)[None], 0)[0]
    z = depth.astype(np.float64)
    lo, hi = np.minimum(z, far), np.maximum(z, far)
    tol = FLOAT32_RTOL * hi
    assert ((out >= lo - tol) & (out <= hi + tol))[changed].all()
    n = candidate.sum()
    assert n > 500 and abs(changed.sum() / n - prob) < SIGMAS * math.sqrt(prob * (1 - prob) / n)


def test_dropout_rate_and_only_pixels_with_depth(rng):
    prob = rng.uniform(0.005, 0.2)
    depth = np.stack([_depth_image(rng, 64, 64, rects=3, holes=0.1) for _ in range(8)])
    k = Intrinsics(50.0, 50.0, 31.5, 31.5, 64, 64)
    reading = _jit_sense(k, _only(dropout=prob))(depth, _poses(rng, (8,)),
                                                 key=jax.random.PRNGKey(int(rng.integers(2**31))))
    out, dropped = np.asarray(reading.depth), np.asarray(reading.dropout)
    valid = np.isfinite(depth) & (depth > 0)
    assert not (dropped & ~valid).any() and (out[dropped] == 0).all()
    np.testing.assert_array_equal(out[valid & ~dropped], depth[valid & ~dropped])
    assert (out[~valid] == 0).all()  # what the z16 stream calls "no depth"
    n = valid.sum()
    assert abs(dropped.sum() / n - prob) < SIGMAS * math.sqrt(prob * (1 - prob) / n)


def test_pose_error_statistics(rng):
    sigma, sigma_rad = rng.uniform(5e-4, 3e-3), math.radians(rng.uniform(0.1, 0.6))
    k = Intrinsics(50.0, 50.0, 3.5, 3.5, 8, 8)
    poses = _poses(rng, (40, 50))
    depth = rng.uniform(0.3, 1.0, (40, 50, 8, 8)).astype(np.float32)
    reading = _jit_sense(k, _only(pose_sigma=sigma, pose_sigma_rad=sigma_rad))(
        depth, poses, key=jax.random.PRNGKey(int(rng.integers(2**31))))
    assert np.asarray(reading.depth).tobytes() == depth.tobytes()  # pose error only: depth as rendered
    reported = np.asarray(reading.poses, np.float64).reshape(-1, 4, 4)
    rot = reported[:, :3, :3]
    np.testing.assert_allclose(rot.transpose(0, 2, 1) @ rot, np.broadcast_to(np.eye(3), rot.shape),
                               atol=POSE_ORTHO_ATOL)
    error = np.linalg.inv(poses.reshape(-1, 4, 4).astype(np.float64)) @ reported  # in the camera frame
    omega = Rotation.from_matrix(error[:, :3, :3]).as_rotvec()
    for x, s in ((error[:, :3, 3], sigma), (omega, sigma_rad)):
        n = x.size
        assert abs(np.std(x) / s - 1) < SIGMAS / math.sqrt(2 * n)
        assert np.abs(x.mean(0)).max() < SIGMAS * s / math.sqrt(len(x))
        assert abs(np.corrcoef(x.T)[np.triu_indices(3, 1)]).max() < SIGMAS / math.sqrt(len(x))


def test_jit_vmap_over_views_and_determinism(rng):
    """jit(vmap(sense)) over views equals jit(sense) view by view, and a fixed key gives the
    same reading bit for bit (another key another one)."""
    k = Intrinsics(50.0, 50.0, 19.5, 13.5, 40, 28)
    config = SensorConfig.d435()
    depth = np.stack([_depth_image(rng, 28, 40, rects=5) for _ in range(4)])
    poses = _poses(rng, (4,))
    keys = jax.random.split(jax.random.PRNGKey(int(rng.integers(2**31))), 4)
    mapped_fn = jax.jit(jax.vmap(functools.partial(sense, intrinsics=k, config=config)))
    mapped, again = mapped_fn(depth, poses, key=keys), mapped_fn(depth, poses, key=keys)
    for a, b in zip(mapped, again):
        assert np.asarray(a).tobytes() == np.asarray(b).tobytes()
    other = mapped_fn(depth, poses, key=jax.vmap(lambda x: jax.random.fold_in(x, 1))(keys))
    assert (np.asarray(other.depth) != np.asarray(mapped.depth)).any()
    assert (np.asarray(other.poses) != np.asarray(mapped.poses)).any()
    looped = [_jit_sense(k, config)(depth[i], poses[i], key=keys[i]) for i in range(4)]
    for i, field in enumerate(mapped._fields):
        m, loop = np.asarray(mapped[i]), np.stack([np.asarray(r[i]) for r in looped])
        if m.dtype == bool:
            np.testing.assert_array_equal(m, loop, err_msg=field)
        else:  # a float32 rounding may move a depth across a 1 mm step: allow one unit there
            atol = config.depth_unit * 1.001 if field == "depth" else 1e-6
            assert np.isclose(m, loop, rtol=FLOAT32_RTOL, atol=atol).all(), field
    # The masks are the geometry's: the same in every batching and for every key.
    shadow, band = sensor.stereo_shadow(depth, k.fx, config.baseline)
    np.testing.assert_array_equal(np.asarray(mapped.shadow), np.asarray(shadow))
    np.testing.assert_array_equal(np.asarray(other.band), np.asarray(band))
    out = np.asarray(mapped.depth)
    assert (out[np.asarray(mapped.shadow) | np.asarray(mapped.band) | np.asarray(mapped.dropout)] == 0).all()


def test_each_effect_draws_from_its_own_stream(rng):
    """Switching dropout off leaves the noise and the pose error draws as they were."""
    k = Intrinsics(50.0, 50.0, 19.5, 13.5, 40, 28)
    depth = np.stack([_depth_image(rng, 28, 40, rects=5, holes=0.0) for _ in range(2)])
    poses = _poses(rng, (2,))
    key = jax.random.PRNGKey(int(rng.integers(2**31)))
    base = dict(disparity_noise_px=0.08, pose_sigma=1e-3, pose_sigma_rad=1e-3)
    a = _jit_sense(k, _only(**base))(depth, poses, key=key)
    b = _jit_sense(k, _only(**base, dropout=0.3))(depth, poses, key=key)
    kept = ~np.asarray(b.dropout)
    np.testing.assert_array_equal(np.asarray(a.depth)[kept], np.asarray(b.depth)[kept])
    np.testing.assert_array_equal(np.asarray(a.poses), np.asarray(b.poses))
