"""Backends as explicit arguments (environment variables only override), and MuJoCo Warp's
contact buffers checked after every call: an overflow grows the buffer and reruns."""

import numpy as np
import pytest

from jaxzms.cloud import drivers, shapes
from jaxzms.cloud.capacity import CapacityError
from jaxzms.kernels import neighbours, voxel
from jaxzms.sim import contact_buffers as cb


def test_the_ball_walk_and_voxel_grid_take_impl_and_the_environment_overrides(monkeypatch):
    monkeypatch.delenv(neighbours.WALK_ENV, raising=False)
    monkeypatch.delenv(voxel.VOXEL_ENV, raising=False)
    assert neighbours.walk_backend(100, "xla") == "xla"
    assert neighbours.walk_backend(100, "blocked") == "blocked"
    assert voxel.voxel_backend("xla") == "xla"
    with pytest.raises(ValueError, match="JAXZMS_WALK"):
        neighbours.walk_backend(100, "nope")
    monkeypatch.setenv(neighbours.WALK_ENV, "xla")
    assert neighbours.walk_backend(100, "blocked") == "blocked"  # the explicit argument wins
    assert neighbours.walk_backend(100, "auto") == "xla"  # the variable chooses under auto
    monkeypatch.setenv(voxel.VOXEL_ENV, "nope")
    assert voxel.voxel_backend("xla") == "xla"
    with pytest.raises(ValueError, match="JAXZMS_VOXEL"):
        voxel.voxel_backend("auto")
    monkeypatch.delenv(voxel.VOXEL_ENV)
    monkeypatch.delenv(neighbours.WALK_ENV)
    pts = shapes.sphere(3000, 0.05, seed=1)
    a, b = drivers.zms(pts, 0.01, impl="xla"), drivers.zms(pts, 0.01, impl="blocked")
    np.testing.assert_array_equal(a.count, b.count)
    np.testing.assert_allclose(a.shift, b.shift, atol=1e-7)


def test_contact_counts_within_the_buffers_pass_and_an_overflow_is_never_passed():
    bufs = cb.Buffers(contacts_per_world=8, rows_per_world=32)
    assert bufs.sizes(4) == {"naconmax": 32, "njmax": 32}
    fits = np.array([[[30, 20]], [[32, 31]]])  # (worlds, samples, (contacts of all worlds, rows))
    assert cb.needs(fits, bufs, nworld=4) is None
    need = cb.needs(np.array([[33, 10]]), bufs, nworld=4)
    assert need == cb.Buffers(9, 32)
    assert cb.grown(bufs, need) == cb.Buffers(16, 32)
    assert cb.needs(np.array([[0, 40]]), bufs, nworld=4) == cb.Buffers(8, 40)


def test_a_call_that_overflows_is_rerun_with_grown_buffers_until_it_fits():
    seen = []

    def call(bufs):  # a fake rollout that needs 50 contacts per world in 2 worlds
        seen.append(bufs)
        return f"ran at {bufs.contacts_per_world}", np.array([[100, 10], [100, 12]])

    out, bufs = cb.run_with_buffers(call, cb.Buffers(8, 64), nworld=2, what="test")
    assert [b.contacts_per_world for b in seen] == [8, 50] and out == "ran at 50"
    assert bufs == cb.Buffers(50, 64)
    with pytest.raises(CapacityError, match="overflowed"):
        cb.run_with_buffers(lambda b: (None, np.array([[10 * b.contacts_per_world, 0]])), cb.Buffers(1, 1),
                            nworld=1, what="test")  # a need that always outgrows the buffer


def test_warp_counts_of_impl_jax_data_are_zero():
    import mujoco
    from mujoco import mjx

    m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1 1 0.1' type='box'/>"
                                       "</worldbody></mujoco>")
    np.testing.assert_array_equal(cb.warp_counts(mjx.make_data(m)), [0, 0])


def test_the_impl_literals_name_the_implementations():
    """`WalkImpl` / `VoxelImpl` (the annotations of every `impl=`) list exactly the walks and
    groupings `walk_backend` / `voxel_backend` take."""
    import typing

    assert set(typing.get_args(neighbours.WalkImpl)) == set(neighbours.WALK_IMPLS)
    assert set(typing.get_args(voxel.VoxelImpl)) == set(voxel.VOXEL_IMPLS)
