"""The counting-sorted Warp walk (`impl="warp_sorted"`, jaxzms.kernels.warp_sorted_walk), on
Warp's CPU backend, against cKDTree's closed balls (float64) and against the default walk, on
fresh random clouds: uniform, one crowded cell, a sphere surface, far-apart parts (the hashed
layout), masked and NaN rows, points exactly rho apart, a batch of clouds, and the gradients."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxzms
from jaxzms.cloud import shapes
from jaxzms.kernels import ball_grad, neighbours, warp_sorted_variants, warp_sorted_walk, warp_walk
from jaxzms.kernels.overflow import Overflow
from oracles import ambiguous_balls, ball_index_matrix, ball_zms, zms_vjp
from tolerances import (
    FLOAT32_ULP_ATOL,
    GRAD_ORACLE_ATOL,
    WALK_S1_SAME_ATOL,
    ZMS_ORACLE_ATOL,
    ZMS_SAME_SUMS_ATOL,
)

pytestmark = pytest.mark.skipif(not warp_walk.available(), reason="warp-lang not installed")

ROWS = 2999
"""Rows of every test cloud (no multiple of a block size or of 64); padding rows are NaN."""

zms_jit = jax.jit(jaxzms.zero_moment_shift, static_argnames=("cell_capacity", "impl"))


def _cloud(rng, kind):
    """(ROWS, 3) float32 cloud of one kind (NaN rows included), its valid mask, a radius."""
    n = ROWS - int(rng.integers(50, 200))
    radius = float(rng.uniform(0.004, 0.008))
    if kind == "uniform":
        pts = rng.uniform(0, 0.06, (n, 3))
    elif kind == "crowded":  # most points in one cell: what cuts a fixed-capacity walk
        pts = np.concatenate([rng.uniform(0, 0.5 * radius, (2 * n // 3, 3)),
                              rng.uniform(-0.02, 0.02, (n - 2 * n // 3, 3))])
    elif kind == "sphere":
        pts = shapes.sphere(n, 0.03, seed=int(rng.integers(2**31)))
    else:  # "apart": two clusters metres apart: the box has too many cells, keys are hashed
        pts = rng.uniform(0, 0.03, (n, 3)) + np.where(np.arange(n)[:, None] < n // 2, 0.0, [2.0, -1.5, 0.7])
    pts = np.concatenate([pts + rng.uniform(-1, 1, 3), np.full((ROWS - n, 3), np.nan)]).astype(np.float32)
    rng.shuffle(pts)
    valid = rng.random(ROWS) > 0.05  # masked rows: neither queried nor anyone's neighbour
    return pts, valid, radius


@pytest.mark.parametrize("kind", ["uniform", "crowded", "sphere", "apart"])
def test_matches_ckdtree_closed_balls_with_masks_and_no_capacity(rng, kind):
    pts, valid, radius = _cloud(rng, kind)
    use = valid & np.all(np.isfinite(pts), 1)
    res = jax.device_get(zms_jit(pts, radius, valid=valid, cell_capacity=8, impl="warp_sorted"))
    shift, count = ball_zms(pts, radius, use)
    ok = use & ~ambiguous_balls(pts, radius, use)
    assert ok.sum() > 0.9 * use.sum()
    np.testing.assert_array_equal(res.count[ok], count[ok])
    assert np.abs(res.shift[ok] - shift[ok]).max() <= ZMS_ORACLE_ATOL
    np.testing.assert_array_equal(res.count[~use], 0)
    assert np.all(res.shift[~use] == 0) and np.all(res.moment[~use] == 0)
    # cell_capacity 8 bounds nothing here: every row exact, BALL_OVER the only flag
    assert res.exact.all() and not np.any(res.flags & int(Overflow.CELL_CUT))
    np.testing.assert_array_equal(res.flags != 0, use & (res.count > 8))
    cells = jax.device_get(warp_sorted_walk.build_sorted_cells(jnp.asarray(np.nan_to_num(pts)),
                                                              jnp.asarray(use), radius))
    assert cells.extent[3] == (kind != "apart"), "dense keys for a compact cloud, hashed for far-apart parts"
    if kind == "crowded":
        fixed = jax.device_get(zms_jit(pts, radius, valid=valid, cell_capacity=8))
        assert (~fixed.exact[use]).mean() > 0.6, "the fixed-capacity walk should cut the crowded cell"


def test_sorted_cells_are_a_counting_sort_by_key(rng):
    pts, valid, radius = _cloud(rng, "uniform")
    use = valid & np.all(np.isfinite(pts), 1)
    p = jnp.asarray(np.nan_to_num(pts))
    ws = warp_sorted_walk
    for sort in ws.SORTS:
        cells = jax.device_get(ws.build_sorted_cells(p, jnp.asarray(use), radius, sort=sort))
        assert cells.extent[3] == 1
        np.testing.assert_array_equal(np.sort(cells.order), np.arange(ROWS))
        k = int(use.sum())
        assert use[cells.order[:k]].all() and not use[cells.order[k:]].any(), "invalid rows last"
        np.testing.assert_array_equal(cells.sorted_points[:k, :3], pts[cells.order[:k]])
        assert np.all(np.isinf(cells.sorted_points[k:, :3]))
        assert cells.start[0] == 0 and cells.start[-1] == k
        assert np.all(np.diff(cells.start) >= 0)
        # each row's key run holds it: the dense key of its cell, from the frame
        frame, ext = cells.frame, cells.extent
        cell = np.floor((cells.sorted_points[:k, :3] - frame[:3]) / frame[3]).astype(np.int64)
        key = cell[:, 0] + ext[0] * (cell[:, 1] + ext[1] * cell[:, 2])
        rows = np.arange(k)
        assert np.all((cells.start[key] <= rows) & (rows < cells.start[key + 1]))
        if sort == "stable":  # input order within a cell
            assert np.all(np.diff(cells.order[:k])[np.diff(key) == 0] > 0)


def test_points_exactly_rho_apart_are_in_each_others_closed_balls():
    """A lattice of spacing rho = 2^-6 m with coordinates exact in float32: each point's ball
    holds itself and its axis neighbours at exactly rho (diagonals are sqrt(2) rho away)."""
    rho = 2.0**-6
    g = np.arange(7) * rho
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) + 0.5
    pts = pts.astype(np.float32)
    res = jax.device_get(zms_jit(pts, rho, impl="warp_sorted"))
    idx = np.rint((pts - 0.5) / rho).astype(int)
    want = 1 + np.sum((idx > 0) & (idx < 6), 1) * 2 + np.sum((idx == 0) | (idx == 6), 1)
    np.testing.assert_array_equal(res.count, want)
    np.testing.assert_array_equal(res.count, ball_zms(pts, rho)[1])  # cKDTree: distance <= r
    interior = np.all((idx > 0) & (idx < 6), 1)
    assert np.abs(res.shift[interior]).max() <= FLOAT32_ULP_ATOL


@pytest.mark.parametrize("kind", ["sphere", "crowded"])
def test_agrees_with_the_default_walk_to_float32_rounding(rng, kind):
    pts, valid, radius = _cloud(rng, kind)
    use = valid & np.all(np.isfinite(pts), 1)
    ok = use & ~ambiguous_balls(pts, radius, use)
    cap = 4096  # enough for the default walk to be exact too
    ref = jax.device_get(zms_jit(pts, radius, valid=valid, cell_capacity=cap))
    new = jax.device_get(zms_jit(pts, radius, valid=valid, cell_capacity=cap, impl="warp_sorted"))
    assert ref.exact.all()
    np.testing.assert_array_equal(new.count[ok], ref.count[ok])
    assert np.abs(new.shift[use] - ref.shift[use]).max() <= ZMS_SAME_SUMS_ATOL
    p, u = jnp.asarray(np.nan_to_num(pts)), jnp.asarray(use)
    xla = jax.device_get(neighbours.xla_ball_walk(p, u, radius, cap, second=True))
    for sort in warp_sorted_walk.SORTS:
        s1, cnt, trunc, s2 = jax.device_get(warp_sorted_walk.sorted_ball_walk(p, u, radius, second=True,
                                                                               sort=sort))
        assert not trunc.any()
        np.testing.assert_array_equal(cnt[ok], xla[1][ok])
        # per-point means: a crowded ball's raw sums reach metres, rounded by ~1e-5 over ~2,000 adds
        per = np.maximum(cnt[use], 1)[:, None]
        assert np.abs(s1[use] - xla[0][use]).max(initial=0) <= WALK_S1_SAME_ATOL * per.max() / 100
        assert np.abs((s1[use] - xla[0][use]) / per).max() <= ZMS_SAME_SUMS_ATOL
        assert np.abs((s2[use] - xla[3][use]) / per).max() <= ZMS_SAME_SUMS_ATOL * radius


def test_a_batch_of_clouds_and_radii_under_vmap(rng):
    clouds = [_cloud(rng, kind) for kind in ("uniform", "sphere", "apart")]
    pts = np.stack([c[0] for c in clouds])
    valid = np.stack([c[1] for c in clouds])
    radii = np.array([c[2] for c in clouds], np.float32)
    fn = jax.jit(jax.vmap(lambda p, v, r: jaxzms.zero_moment_shift(p, r, valid=v, impl="warp_sorted")))
    res = jax.device_get(fn(pts, valid, radii))
    for b in range(len(clouds)):
        use = valid[b] & np.all(np.isfinite(pts[b]), 1)
        shift, count = ball_zms(pts[b], float(radii[b]), use)
        ok = use & ~ambiguous_balls(pts[b], float(radii[b]), use)
        np.testing.assert_array_equal(res.count[b][ok], count[ok])
        assert np.abs(res.shift[b][ok] - shift[ok]).max() <= ZMS_ORACLE_ATOL
        assert res.exact[b].all()


def test_gradients_run_the_sorted_value_walk_and_match_the_fixed_ball_oracle(rng, monkeypatch):
    pts, valid, radius = _cloud(rng, "uniform")
    pts = pts[:600]
    use = valid[:600] & np.all(np.isfinite(pts), 1)
    use &= ~ambiguous_balls(pts, radius, use)  # no pair near a sphere: the balls are float64's
    g = rng.normal(size=pts.shape).astype(np.float32)
    calls = []
    real = warp_sorted_walk.sorted_value_walk
    monkeypatch.setattr(warp_sorted_walk, "sorted_value_walk",
                        lambda *a, **k: calls.append(k["term"]) or real(*a, **k))

    def loss(p):
        return jnp.sum(jaxzms.zero_moment_shift(p, radius, valid=use, impl="warp_sorted").shift * g)

    grad = np.asarray(jax.grad(loss)(jnp.asarray(np.nan_to_num(pts))))
    assert set(calls) == {"first"}
    assert np.all(grad[~use] == 0)
    want = zms_vjp(pts[use], radius, g[use])
    assert np.abs(grad[use] - want).max() <= GRAD_ORACLE_ATOL * np.abs(want).max()
    # the tangent term of the normals' derivatives against NumPy sums over cKDTree balls
    v = rng.normal(size=pts.shape).astype(np.float32)
    got = np.asarray(ball_grad.value_sums(jnp.asarray(np.nan_to_num(pts)), jnp.asarray(use), radius, 8, v,
                                          ball_grad.tangent_term, 9, "warp_sorted"))
    idx, mask = ball_index_matrix(pts[use], radius)
    pp, vv = pts[use].astype(np.float64), v[use].astype(np.float64)
    d, w = pp[idx] - pp[:, None], vv[idx] * mask[..., None]
    pairs = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]
    want = np.concatenate([w.sum(1), np.stack([(w[..., a] * d[..., b] + d[..., a] * w[..., b]).sum(1)
                                               for a, b in pairs], -1)], -1)
    assert np.abs(got[use] - want).max() <= GRAD_ORACLE_ATOL * np.abs(want).max()
    assert calls[-1] == "tangent"
    # the normals' transpose term (values (G1, G2), nine columns) against the per-query XLA walk
    g9 = jnp.asarray(rng.normal(size=(len(pts), 9)).astype(np.float32))
    args = (jnp.asarray(np.nan_to_num(pts)), jnp.asarray(use), radius, 1024, g9, ball_grad.transpose_term, 3)
    got = np.asarray(ball_grad.value_sums(*args, "warp_sorted"))
    want = np.asarray(ball_grad.xla_value_sums(*args))
    assert calls[-1] == "transpose"
    assert np.abs(got[use] - want[use]).max() <= GRAD_ORACLE_ATOL * np.abs(want[use]).max()


VARIANT_NAMES = [name for name in warp_sorted_variants.VARIANTS if name != "warp_sorted"]


@pytest.mark.parametrize("impl", VARIANT_NAMES)
@pytest.mark.parametrize("kind", ["uniform", "crowded", "sphere", "apart"])
def test_every_variant_matches_ckdtree_and_the_default_counts(rng, kind, impl):
    """Each variant (`warp_sorted_variants.VARIANTS`) exact: cKDTree's counts away from ball
    boundaries, the default's counts everywhere, its shifts to float32 rounding."""
    pts, valid, radius = _cloud(rng, kind)
    use = valid & np.all(np.isfinite(pts), 1)
    res = jax.device_get(zms_jit(pts, radius, valid=valid, cell_capacity=8, impl=impl))
    ref = jax.device_get(zms_jit(pts, radius, valid=valid, cell_capacity=8, impl="warp_sorted"))
    shift, count = ball_zms(pts, radius, use)
    ok = use & ~ambiguous_balls(pts, radius, use)
    np.testing.assert_array_equal(res.count[ok], count[ok])
    assert np.abs(res.shift[ok] - shift[ok]).max() <= ZMS_ORACLE_ATOL
    np.testing.assert_array_equal(res.count, ref.count)  # the same float32 balls
    assert np.abs(res.shift - ref.shift).max() <= ZMS_SAME_SUMS_ATOL
    np.testing.assert_array_equal(res.flags, ref.flags)
    assert np.all(res.shift[~use] == 0) and np.all(res.count[~use] == 0)


def test_variant_layouts_and_the_lean_frame(rng):
    """The hashed variant never takes the dense layout; the dense one grows the table only for
    large clouds; the lean build's frame and extent are the default's, bit for bit; the split
    walk's partial sums add up to the one-lane walk's."""
    v = warp_sorted_variants
    big = v.DENSE_GROW_MIN_POINTS
    assert v.table_size(big, v.VARIANTS["warp_sorted_dense"]) == 8 * v.table_size(big)
    assert v.table_size(ROWS, v.VARIANTS["warp_sorted_dense"]) == v.table_size(ROWS)
    assert v.lanes(ROWS, v.VARIANTS["warp_sorted_split"]) == 3
    assert v.lanes(v.SPLIT_MAX_POINTS, v.Variant(split=3)) == 1
    with pytest.raises(ValueError, match="split"):
        v.lanes(ROWS, v.Variant(split=2))
    with pytest.raises(ValueError, match="unroll"):
        v.lanes(ROWS, v.Variant(unroll=2))
    for kind in ("uniform", "sphere", "apart"):
        pts, valid, radius = _cloud(rng, kind)
        use = jnp.asarray(valid & np.all(np.isfinite(pts), 1))
        p = jnp.asarray(np.nan_to_num(pts))
        table = v.table_size(ROWS)
        frame, extent = jax.device_get(warp_sorted_walk.grid_extent(p, use, radius, table))
        lean = jax.device_get(warp_sorted_walk.grid_extent(p, use, radius, table, v.Variant(lean=True)))
        np.testing.assert_array_equal(lean[0], frame)
        np.testing.assert_array_equal(lean[1], extent)
        hashed = jax.device_get(warp_sorted_walk.grid_extent(p, use, radius, table, v.Variant(dense=0)))
        assert hashed[1][3] == 0 and np.array_equal(hashed[1][:3], extent[:3])
        if kind == "uniform":  # a box of ~30^3 cells: over the default's dense limit, under 8x of it
            small = 0.06 / 30
            assert not warp_sorted_walk.grid_extent(p, use, small, table)[1][3]
            assert warp_sorted_walk.grid_extent(p, use, small, 8 * table, v.Variant(dense=8))[1][3]
        cells = warp_sorted_walk.build_sorted_cells(p, use, radius)
        one = jax.device_get(warp_sorted_walk.walk_sorted_cells(cells))
        for split, unroll in ((3, 1), (9, 1), (1, 4), (3, 4)):
            many = jax.device_get(warp_sorted_walk.walk_sorted_cells(cells, split=split, unroll=unroll))
            np.testing.assert_array_equal(many[1], one[1])
            per = np.maximum(one[1], 1)[:, None]
            assert np.abs((many[0] - one[0]) / per).max() <= ZMS_SAME_SUMS_ATOL
            if split == 1:  # the unrolled walk adds in the default's order: the same sums
                np.testing.assert_array_equal(many[0], one[0])


@pytest.mark.parametrize("impl", ["warp_sorted2", "warp_sorted_hashed"])
def test_variants_under_vmap_and_their_gradients(rng, impl):
    clouds = [_cloud(rng, kind) for kind in ("uniform", "apart")]
    pts = np.stack([c[0] for c in clouds])
    valid = np.stack([c[1] for c in clouds])
    radii = np.array([c[2] for c in clouds], np.float32)
    fn = jax.jit(jax.vmap(lambda p, v, r: jaxzms.zero_moment_shift(p, r, valid=v, impl=impl)))
    ref = jax.jit(jax.vmap(lambda p, v, r: jaxzms.zero_moment_shift(p, r, valid=v, impl="warp_sorted")))
    res, want = jax.device_get(fn(pts, valid, radii)), jax.device_get(ref(pts, valid, radii))
    np.testing.assert_array_equal(res.count, want.count)
    assert np.abs(res.shift - want.shift).max() <= ZMS_SAME_SUMS_ATOL
    p, use = jnp.asarray(np.nan_to_num(pts[0][:600])), valid[0][:600] & np.all(np.isfinite(pts[0][:600]), 1)
    g = jnp.asarray(rng.normal(size=p.shape).astype(np.float32))

    def loss(x, name):
        return jnp.sum(jaxzms.zero_moment_shift(x, float(radii[0]), valid=use, impl=name).shift * g)

    got, want = np.asarray(jax.grad(loss)(p, impl)), np.asarray(jax.grad(loss)(p, "warp_sorted"))
    assert np.abs(got - want).max() <= GRAD_ORACLE_ATOL * np.abs(want).max()
