"""The four ball walks (the fused Pallas kernel: on GPU, else Pallas's interpreter; its lax.map
version; the Warp kernel, on GPU or Warp's CPU backend, where warp-lang is installed; the
per-query XLA walk) against NumPy brute force and against each other, on fresh random clouds."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxzms
from jaxzms.kernels import neighbours, warp_walk
from jaxzms.kernels.fused_walk import blocked_ball_walk, fused_ball_walk
from oracles import ambiguous_balls
from tolerances import (
    RAYLEIGH_ATOL,
    RAYLEIGH_RTOL,
    WALK_S1_ORACLE_ATOL,
    WALK_S1_SAME_ATOL,
    WALK_S2_ORACLE_ATOL,
    ZMS_SAME_SUMS_ATOL,
)

INTERPRET = jax.default_backend() != "gpu"


def _cloud(rng, n, kind):
    if kind == "surface":
        p = rng.normal(size=(n, 3))
        p = 0.04 * p / np.linalg.norm(p, axis=1, keepdims=True) + rng.normal(0, 1e-3, (n, 3))
    else:
        p = rng.random((n, 3)) * 0.05
    return (p + rng.uniform(-1, 1, 3)).astype(np.float32)


def _brute(points, use, radius):
    """float64 sums of d = p - q and d d^T over each closed ball, and counts (N x N)."""
    p = points.astype(np.float64)
    d = p[None, :, :] - p[:, None, :]  # [q, p]
    inside = (np.sum(d * d, axis=-1) <= radius**2) & use[None, :] & use[:, None]
    s1 = np.einsum("qp,qpi->qi", inside, d)
    pairs = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]
    s2 = np.stack([np.einsum("qp,qp->q", inside, d[..., a] * d[..., b]) for a, b in pairs], -1)
    return s1, inside.sum(1), s2


WALKS = {
    "fused": lambda p, u, r: fused_ball_walk(p, u, r, 512, second=True, block_q=32, block_c=16,
                                             interpret=INTERPRET),
    "blocked": lambda p, u, r: blocked_ball_walk(p, u, r, 512, second=True, block_q=32, block_c=16),
    "xla": lambda p, u, r: jax.jit(neighbours.xla_ball_walk, static_argnums=3,
                                   static_argnames="second")(p, u, r, 512, second=True),
    "warp": lambda p, u, r: warp_walk.warp_ball_walk(p, u, r, 512, second=True),
}
NEEDS_WARP = pytest.mark.skipif(not warp_walk.available(), reason="warp-lang not installed")


def _walks():
    return [pytest.param(w, marks=NEEDS_WARP) if w == "warp" else w for w in sorted(WALKS)]


@pytest.mark.parametrize("walk", _walks())
@pytest.mark.parametrize("kind", ["surface", "volume"])
def test_every_walk_matches_brute_force(rng, kind, walk):
    n = 1500
    pts = _cloud(rng, n, kind)
    use = rng.random(n) > 0.1
    radius = 0.008
    s1, cnt, trunc, s2 = jax.device_get(WALKS[walk](jnp.asarray(pts), jnp.asarray(use), radius))
    b1, bc, b2 = _brute(pts, use, radius)
    ok = use & ~ambiguous_balls(pts, radius, use)
    assert ok.sum() > 0.8 * n
    assert not trunc[use].any()
    np.testing.assert_array_equal(cnt[ok], bc[ok])
    assert np.abs(s1[ok] - b1[ok]).max() <= WALK_S1_ORACLE_ATOL
    assert np.abs(s2[ok] - b2[ok]).max() <= WALK_S2_ORACLE_ATOL
    assert bc[ok].mean() > 10, "balls should hold many points"


def test_fused_walk_equals_xla_walk_with_cut_cells_and_vmap(rng):
    """Small cell_capacity cuts cells: both walks scan the same first cell_capacity points of each slot and
    flag the same queries; vmapped over radii as a sweep does."""
    pts = jnp.asarray(_cloud(rng, 1200, "volume"))
    use = jnp.asarray(rng.random(1200) > 0.05)
    radii = jnp.array([0.004, 0.012])
    fused = jax.vmap(lambda r: fused_ball_walk(pts, use, r, 8, block_q=64, block_c=32,
                                               interpret=INTERPRET))(radii)
    blocked = jax.vmap(lambda r: blocked_ball_walk(pts, use, r, 8, block_q=32, block_c=16))(radii)
    xla = jax.vmap(lambda r: neighbours.xla_ball_walk(pts, use, r, 8))(radii)
    fused, blocked, xla = jax.device_get((fused, blocked, xla))
    others = [fused, blocked]
    if warp_walk.available():
        others.append(jax.device_get(jax.vmap(lambda r: warp_walk.warp_ball_walk(pts, use, r, 8))(radii)))
    u = np.asarray(use)
    assert xla[2][:, u].any(), "the test should cut some cells"
    for out in others:
        np.testing.assert_array_equal(out[2][:, u], xla[2][:, u])
        np.testing.assert_array_equal(out[1][:, u], xla[1][:, u])
        assert np.abs(out[0][:, u] - xla[0][:, u]).max() <= WALK_S1_SAME_ATOL


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["fused", "blocked", pytest.param("warp", marks=NEEDS_WARP)])
def test_walk_backend_choice(rng, monkeypatch, backend):
    monkeypatch.setenv(neighbours.WALK_ENV, backend)
    assert neighbours.walk_backend() == backend
    pts = _cloud(rng, 600, "surface")
    res = jaxzms.zero_moment_shift(pts, 0.008, cell_capacity=256)  # through the chosen walk
    nr = jaxzms.estimate_normals(pts, 0.008, cell_capacity=256)
    monkeypatch.setenv(neighbours.WALK_ENV, "xla")
    ref = jaxzms.zero_moment_shift(pts, 0.008, cell_capacity=256)
    nref = jaxzms.estimate_normals(pts, 0.008, cell_capacity=256)
    np.testing.assert_array_equal(res.count, ref.count)
    assert np.abs(np.asarray(res.shift) - np.asarray(ref.shift)).max() <= ZMS_SAME_SUMS_ATOL
    np.testing.assert_array_equal(nr.count, nref.count)
    # Each normal minimises the Rayleigh quotient of its ball's covariance (float64 brute
    # force): robust where the two smallest eigenvalues nearly tie and the vector itself is
    # ill-defined.
    s1, cnt, s2 = _brute(pts, np.ones(len(pts), bool), 0.008)
    planar = cnt >= 3
    assert planar.mean() > 0.9
    m = s1[planar] / cnt[planar, None]
    e = s2[planar] / cnt[planar, None]
    xx, yy, zz, xy, xz, yz = e.T
    cov = np.stack([np.stack([xx, xy, xz], -1), np.stack([xy, yy, yz], -1), np.stack([xz, yz, zz], -1)], -2)
    cov -= m[:, :, None] * m[:, None, :]
    lam = np.linalg.eigvalsh(cov)
    scale = lam.sum(1)
    for normal in (nr.normal, nref.normal):
        v = np.asarray(normal, np.float64)[planar]
        quotient = np.einsum("ni,nij,nj->n", v, cov, v)
        assert np.all(quotient - lam[:, 0] <= RAYLEIGH_RTOL * scale + RAYLEIGH_ATOL)
    monkeypatch.setenv(neighbours.WALK_ENV, "triton")
    with pytest.raises(ValueError, match="JAXZMS_WALK"):
        neighbours.walk_backend()
    monkeypatch.setenv(neighbours.WALK_ENV, "auto")
    big = neighbours.CPU_BLOCKED_MAX_POINTS + 1
    gpu = neighbours.GPU_WALK if warp_walk.available() else (
        "fused" if neighbours.pallas_triton_available() else "xla")
    expect = {"cpu": ("blocked", "xla"), "gpu": (gpu, gpu)}.get(jax.default_backend(), ("xla", "xla"))
    assert (neighbours.walk_backend(100), neighbours.walk_backend(big)) == expect
