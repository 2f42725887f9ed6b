"""The kernels under `jax_enable_x64` (the mode a research user turns on before a gradient check):
they run, compute in float32 by design (`checks.float32_kernel`), and give the same bits as in the
default mode, for float32 and float64 inputs alike; gradients too."""

import jax
import jax.numpy as jnp
import numpy as np

import jaxzms
from jaxzms.grasping.config import GraspConfig
from jaxzms.grasping.ranking import rank_grasps
from jaxzms.kernels import camera, tsdf
from oracles import look_at


def _runs(rng):
    """(name, thunk) pairs: each public kernel family once, on fresh random inputs."""
    pts = (rng.normal(size=(600, 3)) * 0.02).astype(np.float32)
    k = camera.Intrinsics(60.0, 60.0, 23.5, 17.5, 48, 36)
    depth = rng.uniform(0.3, 0.5, (2, 36, 48)).astype(np.float32)
    poses = np.stack([look_at(np.array([0.4 + 0.3 * c, 0.3 * s, 0.3]), np.array([0.4, 0.0, 0.0]))
                      for c, s in ((1, 0), (0, 1))]).astype(np.float32)
    grid = tsdf.grid_over_box([0.3, -0.1, -0.05], [0.5, 0.1, 0.1], 0.01)
    cyl = jaxzms.shapes.cylinder(2500, center=(0.45, 0.0, 0.061), seed=int(rng.integers(1 << 30)))

    def loss(q):
        return jnp.sum(jnp.sin(200 * jaxzms.zero_moment_shift(q, 0.006).shift))

    def nloss(q):
        return jnp.sum(jaxzms.estimate_normals(q, 0.008).normal[:, 2] ** 2)

    return [
        ("zms", lambda p: jaxzms.zero_moment_shift(p, 0.006)),
        ("normals", lambda p: jaxzms.estimate_normals(p, 0.008)),
        ("grad", lambda p: jax.grad(loss)(jnp.asarray(p))),
        ("hvp", lambda p: jax.jvp(jax.grad(loss), (jnp.asarray(p),), (jnp.asarray(p[::-1]),))[1]),
        ("normals_grad", lambda p: jax.grad(nloss)(jnp.asarray(p))),
        ("voxel", lambda p: jaxzms.voxel_down_sample(p, 0.004)),
        ("host_zms", lambda p: jaxzms.zms(p, 0.006).shift),
        ("deproject", lambda p: camera.deproject_depth(depth, k)),
        ("tsdf", lambda p: tsdf.integrate(depth, poses, k, grid, trunc=0.02)),
        ("rank", lambda p: rank_grasps(cyl, GraspConfig(), top_k=3).score),
    ], pts


def test_kernels_under_x64_give_the_default_modes_float32_bits(rng):
    """Under x64 with float64 inputs: the same float32 results, bit for bit; a gradient with
    respect to float64 points is float64 (JAX's rule: the input's dtype) holding the same values."""
    runs, pts = _runs(rng)
    want = {name: jax.tree_util.tree_leaves(jax.device_get(fn(pts))) for name, fn in runs}
    with jax.enable_x64(True):
        wide = pts.astype(np.float64)
        got = {name: jax.tree_util.tree_leaves(jax.device_get(fn(wide))) for name, fn in runs}
        shift32 = jaxzms.zero_moment_shift(pts, 0.006).shift  # float32 in: float32 out
    assert shift32.dtype == jnp.float32
    np.testing.assert_array_equal(np.asarray(shift32), np.asarray(want["zms"][0]))
    for name in want:
        for a, b in zip(want[name], got[name], strict=True):
            a, b = np.asarray(a), np.asarray(b)
            derivative = name in ("grad", "hvp", "normals_grad")
            assert b.dtype == (np.float64 if derivative else a.dtype), (name, b.dtype)
            np.testing.assert_array_equal(b, a.astype(b.dtype), err_msg=name)
