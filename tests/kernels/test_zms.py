"""zero_moment_shift and zms against cKDTree, brute force and analytic shapes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxzms
from jaxzms.cloud import capacity, shapes
from jaxzms.common.compile import next_pow2
from jaxzms.kernels.overflow import Overflow
from oracles import ambiguous_balls, ball_zms, brute_zms, neighbour_fullest
from tolerances import (
    FLOAT32_ULP_ATOL,
    PLANE_MEAN_SHIFT_ATOL,
    PLANE_SHIFT_ATOL,
    SPHERE_MEDIAN_RTOL,
    SPHERE_MIN_RADIAL_FRACTION,
    SPHERE_NOISY_RTOL,
    SPHERE_RADIAL_RTOL,
    TRANSLATION_ATOL,
    ZMS_ORACLE_ATOL,
    ZMS_SAME_SUMS_ATOL,
)

zms_jit = jax.jit(jaxzms.zero_moment_shift, static_argnames="cell_capacity")


def _check_against_oracle(points, radius, cell_capacity=256, valid=None):
    res = jax.device_get(zms_jit(points, radius, valid=valid, cell_capacity=cell_capacity))
    shift, count = ball_zms(points, radius, valid)
    ok = ~res.overflow & ~ambiguous_balls(points, radius, valid)
    assert ok.mean() > 0.99, "test cloud should mostly fit the capacity"
    np.testing.assert_array_equal(res.count[ok], count[ok])
    assert np.abs(res.shift[ok] - shift[ok]).max(initial=0) <= ZMS_ORACLE_ATOL
    np.testing.assert_allclose(res.moment[ok], (points + shift)[ok], atol=ZMS_ORACLE_ATOL)
    return res


@pytest.mark.parametrize("kind", ["uniform", "surface", "clustered"])
def test_matches_ckdtree_on_fresh_random_clouds(rng, kind):
    n = 6000
    if kind == "uniform":
        pts = rng.uniform(-0.1, 0.1, (n, 3))
    elif kind == "surface":
        pts = np.concatenate([shapes.sphere(n // 2, 0.05, seed=rng),
                              shapes.box(n // 2, (0.1, 0.06, 0.04), seed=rng)])
    else:  # tight clusters far apart, off the origin: exercises hashing and empty cells
        centres = rng.uniform(-3, 3, (20, 3))
        pts = centres[rng.integers(0, 20, n)] + rng.normal(0, 0.01, (n, 3))
    pts = (pts + rng.uniform(-1, 1, 3)).astype(np.float32)
    radius = float(rng.uniform(0.005, 0.02))
    _check_against_oracle(pts, radius, cell_capacity=512)


def test_matches_brute_force_exactly_small(rng):
    pts = rng.uniform(0, 0.03, (300, 3)).astype(np.float32)
    res = jax.device_get(zms_jit(pts, 0.01, cell_capacity=300))
    shift, count = brute_zms(pts, 0.01)
    assert not res.overflow.any()
    np.testing.assert_array_equal(res.count, count)
    np.testing.assert_allclose(res.shift, shift, atol=ZMS_ORACLE_ATOL)


def test_ball_is_closed_and_includes_the_point():
    # Points exactly rho apart on a line (exact in float32): the closed ball holds both neighbours.
    pts = np.array([[0.0, 0, 0], [0.25, 0, 0], [0.5, 0, 0], [2.0, 0, 0]], np.float32)
    res = jax.device_get(zms_jit(pts, 0.25, cell_capacity=8))
    np.testing.assert_array_equal(res.count, [2, 3, 2, 1])
    np.testing.assert_allclose(res.shift[3], 0.0)  # a lone point is its own ZM
    np.testing.assert_allclose(res.shift[1], 0.0, atol=FLOAT32_ULP_ATOL)
    np.testing.assert_allclose(res.shift[0], [0.125, 0, 0], atol=FLOAT32_ULP_ATOL)


@pytest.mark.parametrize("big_r", [0.05, 0.1])
def test_sphere_analytic_norm(rng, big_r):
    # Densely, evenly sampled sphere: |n_rho| = rho^2 / (4 R) (centroid of the ball's cap).
    centre = np.array([0.3, -0.2, 0.5])
    rho = 0.01
    pts = shapes.fibonacci_sphere(int(40_000 * (big_r / 0.05) ** 2), big_r, center=centre)
    rep = jaxzms.zms(pts, rho, cell_capacity=1024)
    expected = rho**2 / (4 * big_r)
    assert abs(np.median(rep.norm) - expected) / expected < SPHERE_MEDIAN_RTOL
    # The shift points inward, towards the centre, and its mean radial part is the analytic value.
    inward = (centre - pts) / big_r
    radial = np.sum(rep.shift * inward, axis=1)
    assert abs(radial.mean() - expected) / expected < SPHERE_RADIAL_RTOL
    # The spiral lattice's discreteness leaves a tangential residual of ~6 % of the signal.
    assert np.median(radial / np.maximum(rep.norm, 1e-12)) > SPHERE_MIN_RADIAL_FRACTION
    # On a random (noisy) sample the radial mean still holds: noise averages out over points.
    noisy = shapes.sphere(len(pts), big_r, center=centre, seed=rng)
    rep = jaxzms.zms(noisy, rho, cell_capacity=1024)
    radial = np.sum(rep.shift * (centre - noisy) / big_r, axis=1)
    assert abs(radial.mean() - expected) / expected < SPHERE_NOISY_RTOL


def test_plane_has_zero_shift(rng):
    # A square lattice (1 mm) in a randomly rotated plane: interior balls are symmetric, n = 0.
    g = (np.arange(-100, 101) * 1e-3).astype(np.float64)
    lattice = np.column_stack([*(a.ravel() for a in np.meshgrid(g, g)), np.zeros(g.size**2)])
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    pts = (lattice @ q.T + [0.2, 0.1, 0.7]).astype(np.float32)
    # rho = 8.3 mm: no lattice distance sqrt(a^2 + b^2) mm lies near it, so no point sits on a
    # ball's boundary where float32 rounding of the rotation would decide its membership.
    rep = jaxzms.zms(pts, 0.0083, cell_capacity=512)
    interior = np.all(np.abs(lattice[:, :2]) < 0.1 - 0.009, axis=1)
    assert np.abs(rep.norm[interior]).max() < PLANE_SHIFT_ATOL
    # A random sample of a plane: no out-of-plane component, in-plane noise averages to zero.
    flat = shapes.plane(60_000, 0.2, center=(0, 0, 0.7), seed=rng)
    rep = jaxzms.zms(flat, 0.008, cell_capacity=512)
    inner = np.all(np.abs(flat[:, :2]) < 0.1 - 0.008, axis=1)
    assert np.abs(rep.shift[inner, 2]).max() < PLANE_SHIFT_ATOL
    assert np.linalg.norm(rep.shift[inner].mean(axis=0)) < PLANE_MEAN_SHIFT_ATOL


def _dense_and_sparse(rng):
    """500 points in one small ball (its cells hold far more than 64) and 500 spread thin."""
    dense = rng.normal(0, 0.002, (500, 3))
    sparse = rng.uniform(-0.2, 0.2, (500, 3))
    return (np.concatenate([dense, sparse]) + rng.uniform(-1, 1, 3)).astype(np.float32)


def test_cut_cells_are_flagged_on_exactly_the_rows_they_cut(rng):
    """At a too-small cell_capacity the kernel sets CELL_CUT on exactly the rows whose 27
    neighbour slots (the grid it scans, rebuilt in NumPy by `oracles.cell_grid`) hold more
    points than the capacity; rows without it equal brute force, rows with it lost points."""
    pts = _dense_and_sparse(rng)
    radius, cap = 0.01, 64
    res = jax.device_get(zms_jit(pts, radius, cell_capacity=cap))
    slot_max, cell_max = neighbour_fullest(pts, radius)
    cut = (res.flags & Overflow.CELL_CUT) != 0
    assert (cell_max > cap).sum() >= 400, "the dense cluster must overfill its cells"
    assert (slot_max <= cap).sum() >= 300, "most of the sparse points must fit"
    np.testing.assert_array_equal(cut, slot_max > cap)
    # BALL_OVER is informational (the walk's own count above the capacity); nothing else is set.
    np.testing.assert_array_equal((res.flags & Overflow.BALL_OVER) != 0, res.count > cap)
    np.testing.assert_array_equal(res.flags & ~(Overflow.CELL_CUT | Overflow.BALL_OVER), 0)
    np.testing.assert_array_equal(res.overflow, res.flags != 0)
    shift, count = brute_zms(pts, radius)
    clear = ~ambiguous_balls(pts, radius)
    exact = ~cut & clear
    np.testing.assert_array_equal(res.count[exact], count[exact])
    np.testing.assert_allclose(res.shift[exact], shift[exact], atol=ZMS_ORACLE_ATOL)
    # A cut row scans a subset of its ball's candidates: never more points, and in the dense
    # cluster (whose balls hold ~all 500 points) fewer.
    lossy = cut & clear
    assert np.all(res.count[lossy] <= count[lossy])
    assert np.mean(res.count[lossy] < count[lossy]) > 0.9


def test_host_zms_sizes_the_capacity_by_the_fullest_cell_and_is_exact(rng, monkeypatch):
    pts = _dense_and_sparse(rng)
    radius = 0.01
    fullest = int(neighbour_fullest(pts, radius)[0].max())
    assert capacity.fullest_cell(pts, radius) == fullest  # the pre-pass counts the fullest slot
    shift, count = brute_zms(pts, radius)
    clear = ~ambiguous_balls(pts, radius)
    assert count.max() > 64, "balls must hold more than the capacity asked for"

    def check(rep):
        np.testing.assert_array_equal(rep.count[clear], count[clear])
        np.testing.assert_allclose(rep.shift[clear], shift[clear], atol=ZMS_ORACLE_ATOL)
        np.testing.assert_allclose(rep.moment[clear], (pts + shift)[clear], atol=ZMS_ORACLE_ATOL)

    rep = jaxzms.zms(pts, radius, cell_capacity=64)
    # One run at a power of two that covers the fullest slot (and no more than the next one).
    c = rep.cell_capacity
    assert rep.attempts == 1 and c & (c - 1) == 0 and fullest <= c < 2 * max(64, fullest)
    check(rep)
    # Without the pre-pass the run starts too small: run_growing doubles the capacity on each
    # CELL_CUT until no slot is cut, that is up to the first power of two >= the fullest slot.
    monkeypatch.setattr(jaxzms.cloud.drivers, "cell_capacity_for", lambda *args, **kwargs: 1)
    first = max(1, next_pow2(fullest) // 4)
    expect, attempts = first, 1
    while expect < fullest:
        expect, attempts = 2 * expect, attempts + 1
    rep = jaxzms.zms(pts, radius, cell_capacity=first)
    assert (rep.cell_capacity, rep.attempts) == (expect, attempts) and attempts >= 3
    check(rep)


def test_nan_and_invalid_never_leak(rng):
    pts = rng.uniform(0, 0.05, (2000, 3)).astype(np.float32)
    bad = pts.copy()
    bad[::7] = np.nan
    bad[3::11, 1] = np.inf
    mask = rng.random(2000) > 0.2
    res = jax.device_get(zms_jit(bad, 0.01, valid=mask, cell_capacity=512))
    use = mask & np.all(np.isfinite(bad), axis=1)
    shift, count = ball_zms(bad, 0.01, use)
    assert np.all(np.isfinite(res.shift)) and np.all(np.isfinite(res.moment))
    clear = ~ambiguous_balls(bad, 0.01, use)
    np.testing.assert_array_equal(res.count[clear], np.where(use, count, 0)[clear])
    np.testing.assert_allclose(res.shift[clear], shift[clear], atol=ZMS_ORACLE_ATOL)
    assert not res.overflow[~use].any()


def test_empty_and_all_invalid():
    res = jaxzms.zero_moment_shift(np.zeros((0, 3), np.float32), 0.01)
    assert res.shift.shape == (0, 3) and res.count.shape == (0,)
    res = jaxzms.zero_moment_shift(np.full((5, 3), np.nan, np.float32), 0.01)
    assert (np.asarray(res.count) == 0).all() and np.all(np.asarray(res.shift) == 0)
    rep = jaxzms.zms(np.zeros((0, 3)), 0.01)
    assert rep.shift.shape == (0, 3)


@pytest.mark.parametrize(
    "args, match",
    [
        ((np.zeros((4, 2), np.float32), 0.01), "points must have shape"),
        ((np.zeros((4, 3), np.int32), 0.01), "floating-point"),
        ((np.zeros((4, 3), np.float32), 0.0), "radius must be finite and > 0, got 0.0"),
        ((np.zeros((4, 3), np.float32), -1.0), "radius"),
        ((np.zeros((4, 3), np.float32), float("nan")), "radius"),
    ],
)
def test_bad_arguments_raise(args, match):
    with pytest.raises(ValueError, match=match):
        jaxzms.zero_moment_shift(*args)


def test_bad_mask_and_capacity_raise():
    pts = np.zeros((4, 3), np.float32)
    with pytest.raises(ValueError, match="valid must have shape"):
        jaxzms.zms(pts, 0.01, valid=np.ones(3, bool))
    with pytest.raises(ValueError, match="valid must have shape"):
        jaxzms.zero_moment_shift(pts, 0.01, valid=np.ones(3, bool))
    with pytest.raises(ValueError, match="cell_capacity must be a positive int, got 0"):
        jaxzms.zero_moment_shift(pts, 0.01, cell_capacity=0)


def test_vmap_over_radii_and_clouds_equals_loop(rng):
    clouds = rng.uniform(0, 0.1, (3, 1500, 3)).astype(np.float32)
    radii = jnp.array([0.008, 0.012, 0.02], jnp.float32)
    batched = jax.jit(jax.vmap(lambda p, r: jaxzms.zero_moment_shift(p, r, cell_capacity=256)))(clouds, radii)
    for b in range(3):
        one = zms_jit(clouds[b], float(radii[b]), cell_capacity=256)
        np.testing.assert_array_equal(np.asarray(batched.count[b]), np.asarray(one.count))
        np.testing.assert_allclose(np.asarray(batched.shift[b]), np.asarray(one.shift),
                                   atol=ZMS_SAME_SUMS_ATOL)
    sweep = jax.jit(jax.vmap(lambda r: jaxzms.zero_moment_shift(clouds[0], r, cell_capacity=256)))(radii)
    for k in range(3):
        shift, count = ball_zms(clouds[0], float(radii[k]))
        clear = ~ambiguous_balls(clouds[0], float(radii[k]))
        np.testing.assert_array_equal(np.asarray(sweep.count[k])[clear], count[clear])


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    offset=st.tuples(*[st.floats(-5, 5, allow_nan=False)] * 3),
)
def test_translation_equivariance(seed, offset):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 0.05, (800, 3)).astype(np.float32)
    moved = (pts.astype(np.float64) + np.asarray(offset)).astype(np.float32)
    a = jax.device_get(zms_jit(pts, 0.01, cell_capacity=256))
    b = jax.device_get(zms_jit(moved, 0.01, cell_capacity=256))
    # Translating a float32 cloud by up to 5 m rounds its points by up to 2.4e-7 m, which can
    # move a point across a ball boundary; equivariance holds wherever membership is unambiguous.
    d = np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(-1))
    clear = np.all(np.abs(d - 0.01) > TRANSLATION_ATOL, axis=1)
    np.testing.assert_array_equal(a.count[clear], b.count[clear])
    np.testing.assert_allclose(a.shift[clear], b.shift[clear], atol=TRANSLATION_ATOL)


def test_exact_is_true_on_ball_over_rows_and_false_on_cut_cells(rng):
    pts = rng.uniform(0, 0.03, (600, 3)).astype(np.float32)
    slot_max, _ = neighbour_fullest(pts, 0.01)
    fits = int(slot_max.max())
    res = jax.device_get(zms_jit(pts, 0.01, cell_capacity=fits))
    assert np.all(res.exact) and np.any(res.flags & Overflow.BALL_OVER)  # overflow, yet exact
    assert np.all(res.overflow == ((res.flags & Overflow.BALL_OVER) != 0))
    cut = jax.device_get(zms_jit(pts, 0.01, cell_capacity=fits - 1))
    np.testing.assert_array_equal(cut.exact, slot_max <= fits - 1)
    np.testing.assert_allclose(cut.shift[cut.exact], res.shift[cut.exact], atol=ZMS_SAME_SUMS_ATOL)


def test_balls_without_a_plane_are_degenerate_not_exact(rng):
    """All points equal, or all on one line: the PCA normal is undefined, so the rows are
    DEGENERATE (zero normal, not exact) while their ZMS stays exact; a thin strip (0.5 mm by
    2 cm) still spans its plane, and the gradient stays finite."""
    from jaxzms.kernels.overflow import Overflow

    same = np.tile(rng.uniform(0, 1, 3).astype(np.float32), (300, 1))
    t = rng.uniform(0, 0.02, 200)
    line = (rng.uniform(0, 1, 3) + t[:, None] * rng.normal(size=3)).astype(np.float32)
    strip = (rng.uniform(0, 1, (300, 3)) * [0.02, 5e-4, 0]).astype(np.float32)
    for pts, flat in ((same, True), (line, True), (strip, False)):
        res = jaxzms.estimate_normals(pts, 0.004, cell_capacity=1024)
        zms = jaxzms.zero_moment_shift(pts, 0.004, cell_capacity=1024)
        many = np.asarray(res.count) >= (3 if flat else 20)  # a few strip points can be collinear
        assert many.sum() > 100 and np.all(np.asarray(zms.exact))
        assert np.all(np.asarray(res.flags)[many] & Overflow.DEGENERATE) == flat
        assert np.all(np.asarray(res.exact)[many]) != flat
        if flat:
            assert not np.asarray(res.normal).any()
        else:
            np.testing.assert_allclose(np.abs(np.asarray(res.normal)[many, 2]), 1.0, atol=1e-4)
        g = jax.grad(lambda p: jnp.sum(jaxzms.estimate_normals(p, 0.004, cell_capacity=1024).normal ** 2))(
            pts)
        assert np.all(np.isfinite(np.asarray(g)))


def test_radius_gets_a_zero_derivative_with_a_warning_and_one_compile_per_type(rng, caplog):
    """grad with respect to rho is the documented 0 (the balls are held fixed) and says so; the
    host helpers compile once whatever the radius's type (float, np.float32, np.float64, a JAX
    scalar); vmap of normals over clouds equals the loop (it runs cloud by cloud on CPU)."""
    import logging

    from jaxzms.kernels.ball_grad import RADIUS_HAS_NO_DERIVATIVE

    pts = jnp.asarray(rng.uniform(0, 0.02, (300, 3)), jnp.float32)
    with pytest.warns(UserWarning, match="no derivative with respect to the radius"):
        g = jax.grad(lambda r: jnp.sum(jaxzms.zero_moment_shift(pts, r).shift ** 2))(0.004)
    assert float(g) == 0.0 and "returned as 0" in RADIUS_HAS_NO_DERIVATIVE
    with pytest.warns(UserWarning, match="no derivative with respect to the radius"):
        jax.grad(lambda r: jnp.sum(jaxzms.estimate_normals(pts, r).curvature))(0.006)
    host = np.asarray(pts)
    jaxzms.zms(host, 0.006)
    jaxzms.normals(host, 0.006)
    with jax.log_compiles(True), caplog.at_level(logging.WARNING):
        for r in (np.float32(0.006), np.float64(0.007), 0.005, jnp.float32(0.006)):
            jaxzms.zms(host, r)
            jaxzms.normals(host, r)
    kernels = [m for m in caplog.messages if "XLA compilation" in m and "convert_element_type" not in m]
    assert not kernels, kernels
    clouds = np.stack([shapes.sphere(400, 0.02, seed=int(rng.integers(1 << 30))) for _ in range(3)])
    batched = jax.jit(jax.vmap(lambda p: jaxzms.estimate_normals(p, 0.006)))(clouds)
    for i, c in enumerate(clouds):
        one = jaxzms.estimate_normals(c, 0.006)
        np.testing.assert_array_equal(np.asarray(batched.count[i]), np.asarray(one.count))
        np.testing.assert_array_equal(np.asarray(batched.flags[i]), np.asarray(one.flags))
        # The closed-form eigensolve's float32 rounding, fused differently under jit, moves a
        # normal by ~eps x lambda_max / (lambda_1 - lambda_0): the bound per point from its
        # ball's float64 eigenvalues (a brute-force ball), loose only where the two smallest meet.
        from scipy.spatial import cKDTree

        tree = cKDTree(c)
        cond = np.empty(len(c))
        for j, ball in enumerate(tree.query_ball_point(c, 0.006)):
            w = np.linalg.eigvalsh(np.cov(c[ball].T.astype(np.float64), bias=True))
            cond[j] = w[2] / max(w[1] - w[0], 1e-300)
        sine = np.linalg.norm(np.cross(np.asarray(batched.normal[i]), np.asarray(one.normal)), axis=1)
        assert np.all(sine <= 2e-4 + 1e-5 * cond), (sine.max(), cond[np.argmax(sine)])


@pytest.mark.parametrize("offset", [1e2, 1e4, 1e6])
def test_clouds_far_from_the_origin_run_centred_and_the_kernels_flag_them(rng, offset):
    """A sphere moved `offset` metres away (a map frame) in float64: the host helpers re-centre it
    in float64 and return the centred cloud's ZMS, counts, normals and voxels (in the caller's
    frame); the float32 kernels given it directly flag every row PRECISION (not exact); a cloud
    spanning that far even centred warns. Near the origin nothing is flagged."""
    centre = tuple(rng.uniform(-0.5, 0.5, 3))
    cloud = shapes.sphere(2000, 0.03, center=centre, seed=int(rng.integers(1 << 30))).astype(np.float64)
    far = cloud + offset * rng.uniform(0.5, 1.0, 3)
    ref, got = jaxzms.zms(cloud, 0.006), jaxzms.zms(far, 0.006)
    np.testing.assert_array_equal(got.count, ref.count)
    np.testing.assert_allclose(got.shift, ref.shift, atol=1e-7)
    assert got.moment.dtype == np.float64
    np.testing.assert_allclose(got.moment - (far - cloud), ref.moment, atol=1e-6)
    n_ref, n_got = jaxzms.normals(cloud, 0.006), jaxzms.normals(far, 0.006)
    np.testing.assert_allclose(np.abs(np.sum(n_ref.normal * n_got.normal, 1)), 1.0, atol=1e-4)
    v_got = jaxzms.voxel(far, 0.004)  # against float64 NumPy: floor(p / leaf) cells, their means
    _, inverse = np.unique(np.floor(far / 0.004).astype(np.int64), axis=0, return_inverse=True)
    inverse = inverse.ravel()
    want = np.stack([np.bincount(inverse, far[:, k]) for k in range(3)], 1) / np.bincount(inverse)[:, None]
    assert v_got.dtype == np.float64 and v_got.shape == want.shape
    key = lambda v: v[np.lexsort(np.round(v, 4).T)]  # noqa: E731
    np.testing.assert_allclose(key(v_got), key(want), atol=1e-6, rtol=0)
    res = jaxzms.zero_moment_shift(far.astype(np.float32), 0.006)
    assert not np.any(np.asarray(res.exact)) and np.all(np.asarray(res.flags) & Overflow.PRECISION)
    assert np.all(np.asarray(jaxzms.zero_moment_shift(cloud.astype(np.float32), 0.006).exact))
    assert int(jaxzms.voxel_down_sample(far.astype(np.float32), 0.004).flags) & Overflow.PRECISION
    with pytest.warns(UserWarning, match="PRECISION"):
        jaxzms.zms(np.concatenate([cloud, cloud + offset * 100]), 0.006, check_units=False)


def test_odd_inputs_a_research_user_passes_get_clear_errors_or_flags(rng):
    """float16 / bfloat16 clouds are refused by the kernels and host helpers alike (their ~1 mm
    spacing at 1 m made wrong shifts that read exact); ints are refused by both; a radius must be
    a number and a scalar; a ball of 1-2 points has a DEGENERATE (not exact) zero normal; the
    normals' radius derivative is exactly 0."""
    pts = shapes.fibonacci_sphere(500, radius=0.04, center=(1.0, 0.0, 0.0))
    for dtype in (jnp.float16, jnp.bfloat16):
        with pytest.raises(ValueError, match="too coarse"):
            jaxzms.zero_moment_shift(jnp.asarray(pts, dtype), 0.006)
        with pytest.raises(ValueError, match="too coarse"):
            jaxzms.zms(np.asarray(jnp.asarray(pts, dtype)), 0.006)
    with pytest.raises(ValueError, match="floating-point"):
        jaxzms.zms(np.round(pts * 1000).astype(np.int64), 6.0, check_units=False)
    with pytest.raises(ValueError, match="must be a number"):
        jaxzms.zero_moment_shift(pts, "0.006")
    with pytest.raises(ValueError, match="must be a scalar"):
        jaxzms.zero_moment_shift(pts, np.array([0.006, 0.008]))
    pair = np.array([[0.0, 0.0, 0.0], [0.001, 0.0, 0.0], [0.5, 0.5, 0.5]], np.float32)
    res = jaxzms.estimate_normals(pair, 0.004)
    assert not np.any(np.asarray(res.exact)) and np.all(np.asarray(res.flags) & Overflow.DEGENERATE)
    assert not np.asarray(res.normal).any()
    with pytest.warns(UserWarning, match="no derivative with respect to the radius"):
        g = jax.grad(lambda r: jnp.sum(jaxzms.estimate_normals(pts, r, cell_capacity=128).curvature))(0.008)
    assert float(g) == 0.0
