"""Gradients of ZMS and PCA normals with respect to the points (jaxzms.kernels.ball_grad):
against float64 brute force with the balls held fixed, central differences, jvp."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxzms
from oracles import (
    away_from_spheres,
    ball_index_matrix,
    central_differences,
    fixed_ball_normals,
    pose_contact_scores,
    smooth_central_differences,
    zms_vjp,
)
from tolerances import GRAD_FD_RTOL, GRAD_JVP_RTOL, GRAD_ORACLE_ATOL, NORMAL_GRAD_RTOL

RADIUS = 0.01
MARGIN = 0.01 * RADIUS
ROWS = 512
"""Test clouds are padded to this many rows (NaN: invalid), so each function compiles once."""


def _cloud(rng, n, *, surface=False):
    """(ROWS, 3) float32: up to n points in a 4 rho cube (or on a gently curved, noisy patch),
    none near another's sphere, then NaN rows; and the (ROWS,) mask of the points."""
    if surface:
        xy = rng.uniform(0, 4 * RADIUS, (n, 2))
        z = 0.1 * (xy[:, 0] - 2 * RADIUS) ** 2 / RADIUS + rng.normal(0, 0.03 * RADIUS, n)
        pts = np.column_stack([xy, z])
    else:
        pts = rng.uniform(0, 4 * RADIUS, (n, 3))
    pts = (pts + rng.uniform(-1, 1, 3)).astype(np.float32)
    pts = pts[away_from_spheres(pts, RADIUS, MARGIN)]
    out = np.full((ROWS, 3), np.nan, np.float32)
    out[: len(pts)] = pts
    return out, np.arange(ROWS) < len(pts)


def zms_loss(p, g, valid):
    return jnp.sum(jaxzms.zero_moment_shift(p, RADIUS, valid=valid, cell_capacity=256).shift * g)


def normals_loss(p, w, c):  # sign-free in the normals: the PCA sign is arbitrary
    res = jaxzms.estimate_normals(p, RADIUS, cell_capacity=256)
    return jnp.sum(jnp.sum(res.normal * w, 1) ** 2) + jnp.sum(c * res.curvature)


@functools.cache
def _jitted(loss):
    def tangent(p, a, b, v):
        return jax.jvp(lambda q: loss(q, a, b), (p,), (v,))[1]
    return jax.jit(loss), jax.jit(jax.grad(loss)), jax.jit(tangent)


def _check_jvp(loss, p, a, b, grad, rng):
    v = np.where(np.isfinite(p), rng.uniform(-1, 1, p.shape), 0).astype(np.float32)
    tangent = float(_jitted(loss)[2](p, a, b, v))
    scale = np.sum(np.abs(grad * v))
    assert abs(tangent - np.sum(grad * v)) <= GRAD_JVP_RTOL * scale
    return v, scale


def test_zms_grad_matches_fixed_ball_oracle_jvp_and_differences(rng):
    pts, use = _cloud(rng, 500)
    g = rng.normal(size=pts.shape).astype(np.float32)
    grad = np.asarray(_jitted(zms_loss)[1](pts, g, use))
    assert np.all(grad[~use] == 0)
    want = zms_vjp(pts[use], RADIUS, g[use])
    assert np.abs(grad[use] - want).max() <= GRAD_ORACLE_ATOL * np.abs(want).max()
    v, scale = _check_jvp(zms_loss, pts, g, use, grad, rng)
    step = MARGIN / 4  # |v| <= sqrt(3): no pair distance moves by MARGIN
    value = _jitted(zms_loss)[0]
    fd = (float(value(pts + step * v, g, use)) - float(value(pts - step * v, g, use))) / (2 * step)
    assert abs(fd - np.sum(grad * v)) <= GRAD_FD_RTOL * scale


def test_zms_grad_is_zero_on_masked_rows_and_vmaps(rng):
    pts, use = _cloud(rng, 300)
    masked = use.copy()
    masked[:3] = False  # valid points, masked out: neither queried nor neighbours
    g = rng.normal(size=pts.shape).astype(np.float32)
    both = jax.jit(jax.vmap(jax.grad(zms_loss), in_axes=(None, None, 0)))(pts, g, np.stack([use, masked]))
    both = np.asarray(both)
    assert np.all(both[1][~masked] == 0)
    want = zms_vjp(pts[masked], RADIUS, g[masked])
    assert np.abs(both[1][masked] - want).max() <= GRAD_ORACLE_ATOL * np.abs(want).max()
    want = zms_vjp(pts[use], RADIUS, g[use])
    assert np.abs(both[0][use] - want).max() <= GRAD_ORACLE_ATOL * np.abs(want).max()


def test_normals_grad_matches_float64_differences_of_fixed_balls(rng):
    pts, use = _cloud(rng, 160, surface=True)
    p = pts[use]
    idx, mask = ball_index_matrix(p, RADIUS)
    plane = np.zeros(ROWS, bool)
    plane[: len(p)] = mask.sum(1) >= 8  # the loss reads balls that hold a plane's worth of points
    w = (rng.normal(size=pts.shape) * plane[:, None]).astype(np.float32)
    c = (rng.normal(size=ROWS) * plane).astype(np.float32)

    def oracle(q):
        normal, curvature = fixed_ball_normals(q, idx, mask)
        return np.sum(np.sum(normal * w[use], 1) ** 2) + np.sum(c[use] * curvature)

    grad = np.asarray(_jitted(normals_loss)[1](pts, w, c))
    assert np.all(grad[~use] == 0)
    want = central_differences(oracle, p, 1e-7)
    assert np.abs(grad[use] - want).max() <= NORMAL_GRAD_RTOL * np.abs(want).max()


def test_grad_at_100k_points_runs_in_linear_memory(rng):
    """100 k points (a sphere at rho 4 mm, ~40 per ball): the backward is one more walk of the
    grid, no (N, K) neighbour matrix; it compiles and runs in seconds on 2 CPU cores."""
    pts = jaxzms.cloud.shapes.sphere(100_000, 0.1, seed=rng)
    w = rng.normal(size=pts.shape).astype(np.float32)

    def loss(p):  # the normals' backward is the same walk with nine values instead of three
        return jnp.sum(jaxzms.zero_moment_shift(p, 0.004, cell_capacity=64).shift * w)

    compiled = jax.jit(jax.grad(loss)).lower(pts).compile()
    temp = compiled.memory_analysis().temp_size_in_bytes
    shift = jax.jit(lambda p: jaxzms.zero_moment_shift(p, 0.004, cell_capacity=64).shift)
    forward = shift.lower(pts).compile()
    # measured: 46 MB for the gradient, 46 MB for the forward (a 1.2 MB cloud)
    assert temp <= 2 * forward.memory_analysis().temp_size_in_bytes + 16 * pts.nbytes
    grad = np.asarray(compiled(pts))
    assert grad.shape == pts.shape and np.all(np.isfinite(grad))


def test_locomo_pose_score_grad_matches_float64_differences(rng):
    """d R / d points through the cloud's ZMS (balls and pad windows held fixed) and d R / d
    rotation through curved pads' ZMS, against float64 central differences of the NumPy score."""
    from jaxzms.kernels.locomo import LocomoParams, pose_scores
    from jaxzms.sim.gripper_specs import ROBOTIQ_2F85

    radius, margin = 0.008, 0.0001
    yz = rng.uniform([-0.013, -0.021], [0.013, 0.021], (400, 2))
    side = np.where(np.arange(400) % 2 == 0, -1.0, 1.0)
    x = side * (0.02 - 0.6 * yz[:, 0] ** 2 - 0.4 * yz[:, 1] ** 2) + rng.normal(0, 4e-4, 400)
    pts = np.column_stack([x, yz]).astype(np.float32)
    pts = pts[away_from_spheres(pts, radius, margin)]
    valid = np.ones(len(pts), bool)
    params = LocomoParams(gripper=ROBOTIQ_2F85, min_contacts=1)
    ny, nz = ROBOTIQ_2F85.pad_grid()
    pad_shift = rng.normal(0, 3e-4, (2, ny, nz, 3)).astype(np.float32)  # curved pads
    sigma_inv = (np.eye(3) / 1e-3**2).astype(np.float32)
    theta = rng.uniform(-0.1, 0.1, 2)
    rot = np.stack([_rot_x(t) for t in theta]).astype(np.float32)
    centre = rng.uniform(-0.001, 0.001, (2, 3)).astype(np.float32)
    width = np.full(2, 0.04, np.float32)

    def loss(p, r):
        shift = jaxzms.zero_moment_shift(p, radius, cell_capacity=256).shift
        return jnp.sum(pose_scores(p, shift, valid, centre, r, width, pad_shift, sigma_inv, params)[0])

    idx, mask = ball_index_matrix(pts, radius)

    def oracle(p, r):
        shift = np.einsum("nk,nkd->nd", mask / mask.sum(1, keepdims=True), p[idx]) - p
        return np.sum(pose_contact_scores(p, shift, centre, r, width, pad_shift.astype(np.float64),
                                          sigma_inv.astype(np.float64), ROBOTIQ_2F85,
                                          contact_depth=params.contact_depth, clearance=params.clearance,
                                          weights=params.weights))

    g_pts, g_rot = (np.asarray(a) for a in jax.jit(jax.grad(loss, argnums=(0, 1)))(pts, rot))
    assert oracle(pts, rot) > 0.1, "the test poses should touch the patches"
    some = [tuple(k) for k in np.argwhere(np.ones(pts.shape, bool))[rng.choice(pts.size, 120, replace=False)]]
    # A point within 1e-7 of a pad window's edge makes the score jump there; such entries
    # have no derivative and are left out (at most a few of the 120).
    want = smooth_central_differences(lambda p: oracle(p, rot), pts, 1e-7, some)
    known = np.isfinite(want)
    assert known.sum() >= 110 and np.abs(want[known]).max() > 0
    assert np.abs(g_pts[known] - want[known]).max() <= NORMAL_GRAD_RTOL * np.abs(want[known]).max()
    want = smooth_central_differences(lambda r: oracle(pts, r), rot, 1e-7, list(np.ndindex(rot.shape)))
    known = np.isfinite(want)
    assert known.sum() >= 14
    assert np.abs(g_rot[known] - want[known]).max() <= NORMAL_GRAD_RTOL * np.abs(want[known]).max()


def _rot_x(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


@pytest.mark.parametrize("backend", ["xla", "blocked", "fused"])
def test_value_walks_of_every_backend_match_brute_force(rng, backend, monkeypatch):
    """The derivative walks (`ball_grad.value_sums`) of each backend (fused: Pallas's
    interpreter on CPU) against NumPy sums over cKDTree balls: sum_i v_i and v_i d^T + d v_i^T."""
    from jaxzms.kernels import ball_grad
    from jaxzms.kernels.neighbours import WALK_ENV

    monkeypatch.setenv(WALK_ENV, backend)
    pts, use = _cloud(rng, 300)
    use[:2] = False  # masked rows are no one's neighbour
    v = rng.normal(size=(ROWS, 3)).astype(np.float32)
    p = jnp.asarray(np.where(use[:, None], pts, 0.0))
    walk = jax.jit(lambda p, u, v: ball_grad.value_sums(p, u, RADIUS, 256, v, ball_grad.tangent_term, 9))
    got = np.asarray(walk(p, jnp.asarray(use), v))
    idx, mask = ball_index_matrix(pts[use], RADIUS)
    vv, pp = v[use].astype(np.float64), pts[use].astype(np.float64)
    d = pp[idx] - pp[:, None]
    w = vv[idx] * mask[..., None]
    pairs = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]
    want = np.concatenate([w.sum(1), np.stack([(w[..., a] * d[..., b] + d[..., a] * w[..., b]).sum(1)
                                               for a, b in pairs], -1)], -1)
    assert np.abs(got[use] - want).max() <= GRAD_ORACLE_ATOL * np.abs(want).max()


def test_second_derivatives_of_zms_are_exact_and_of_normals_refused(rng):
    """ZMS is linear in the points with the balls fixed, so jvp of grad equals J^T (2 w J v);
    the normals' derivative maps are first order, so a second derivative raises."""
    pts, use = _cloud(rng, 200)
    g = rng.normal(size=pts.shape).astype(np.float32)
    v = np.where(use[:, None], rng.normal(size=pts.shape), 0).astype(np.float32)

    def shift(p):
        return jaxzms.zero_moment_shift(p, RADIUS, valid=use, cell_capacity=256).shift

    @jax.jit
    def both(p, t):
        hv = jax.jvp(jax.grad(lambda q: jnp.sum(shift(q) ** 2 * g)), (p,), (t,))[1]
        jv = jax.jvp(shift, (p,), (t,))[1]
        return hv, jax.vjp(shift, p)[1](2 * g * jv)[0]

    hv, want = (np.asarray(a) for a in both(pts, v))
    assert np.abs(hv - want).max() <= GRAD_ORACLE_ATOL * np.abs(want).max()
    with pytest.raises(NotImplementedError, match="second derivatives of PCA normals"):
        jax.jit(lambda p, t: jax.jvp(jax.grad(lambda q: normals_loss(q, g, g[:, 0])), (p,), (t,)))(pts, v)


def test_every_second_derivative_of_zms_equals_the_fixed_ball_hessian(rng):
    """With the balls fixed, n_rho = (A / c - I) x per coordinate (A the float64 k-d tree's ball
    matrix), so a loss L(n_rho) has the Hessian J^T diag(L'') J: jax.hessian, jacfwd of jacfwd,
    jacrev of jacrev, jvp of grad and vmap of that all equal it, for a nonlinear loss and for
    one linear in the shift (Hessian zero: the case that raised inside custom_linear_solve)."""
    n, k = 40, 300.0
    pts = rng.uniform(0, 3 * RADIUS, (n, 3)).astype(np.float32)
    pts = pts[away_from_spheres(pts, RADIUS, MARGIN)]
    n = len(pts)
    idx, mask = ball_index_matrix(pts, RADIUS)
    a = np.zeros((n, n))
    for i in range(n):
        a[i, idx[i, mask[i]]] = 1
    jac = np.kron(a / a.sum(1, keepdims=True) - np.eye(n), np.eye(3))
    s = jac @ pts.astype(np.float64).reshape(-1)
    want = jac.T @ np.diag(-(k**2) * np.sin(k * s)) @ jac

    def shift(p):
        return jaxzms.zero_moment_shift(p, RADIUS).shift

    def loss(p):
        return jnp.sum(jnp.sin(k * shift(p)))

    def linear(p):
        return shift(p)[0, 0] - 2 * shift(p)[-1, 2]

    tol = GRAD_ORACLE_ATOL * np.abs(want).max()
    v = rng.normal(size=pts.shape).astype(np.float32)
    hvp = jax.jit(lambda p, t: jax.jvp(jax.grad(loss), (p,), (t,))[1])
    for name, h in [("hessian", jax.hessian(loss)), ("jacfwd2", jax.jacfwd(jax.jacfwd(loss))),
                    ("jacrev2", jax.jacrev(jax.jacrev(loss)))]:
        got = np.asarray(jax.jit(h)(pts)).reshape(3 * n, 3 * n)
        assert np.abs(got - want).max() <= tol, name
    assert np.abs(np.asarray(hvp(pts, v)).reshape(-1) - want @ v.reshape(-1)).max() <= tol
    batched = jax.vmap(hvp, in_axes=(None, 0))(pts, np.stack([v, -3 * v]))
    np.testing.assert_allclose(np.asarray(batched[1]), -3 * np.asarray(batched[0]), rtol=1e-5, atol=tol)
    for h in (jax.hessian(linear), jax.jacfwd(jax.jacfwd(linear)), jax.jacrev(jax.jacrev(linear))):
        assert np.abs(np.asarray(jax.jit(h)(pts))).max() == 0.0
    assert np.abs(np.asarray(jax.jvp(jax.grad(linear), (pts,), (v,))[1])).max() == 0.0
