"""Capacities that grow: `capacity.run_growing` with scripted attempts, and the scan pipeline
started far too small, against the NumPy cell grid and brute-force ZMS."""

import numpy as np
import pytest

import jaxzms
from jaxzms.cloud import capacity, pipeline
from jaxzms.cloud.capacity import Capacities, CapacityError, RunOutcome
from jaxzms.common.compile import next_pow2
from jaxzms.kernels.overflow import Overflow
from oracles import ambiguous_balls, brute_zms, neighbour_fullest
from tolerances import ZMS_ORACLE_ATOL


class Scripted:
    """An `attempt` callable that reports the given (flags, need) in turn and records the
    capacities it was called with."""

    def __init__(self, *reports):
        self.reports = list(reports)
        self.seen = []

    def __call__(self, caps: Capacities) -> RunOutcome:
        self.seen.append(caps)
        flags, need = self.reports[min(len(self.seen), len(self.reports)) - 1]
        return RunOutcome(out=len(self.seen), flags=int(flags), need=need, compile_s=1.0, run_s=0.25)


def test_cell_cut_twice_then_done_grows_by_doubling_and_by_need():
    attempt = Scripted((Overflow.CELL_CUT, {}),  # no need known: double
                       (Overflow.CELL_CUT | Overflow.BALL_OVER, {"cell_capacity": 100}),  # need 100 -> 128
                       (Overflow.BALL_OVER, {}))  # informational only: done
    out, info = capacity.run_growing(attempt, Capacities(max_points=1000, cell_capacity=16))
    assert out == 3 and info.attempts == 3
    assert [c.cell_capacity for c in attempt.seen] == [16, 32, 128]
    assert all(c.max_points == 1000 for c in attempt.seen), "only the capacity a bit names grows"
    assert info.capacities == Capacities(max_points=1000, cell_capacity=128)
    assert info.flags == Overflow.BALL_OVER
    assert (info.compile_s, info.run_s) == (3.0, 0.75)
    assert info.to_json()["flags"] == ["BALL_OVER"]


def test_each_bit_grows_its_own_capacity_at_least_fourfold_over_two_cuts():
    attempt = Scripted((Overflow.CELL_CUT | Overflow.VOXELS_FULL, {"max_points": 3000}),
                       (Overflow.CELL_CUT, {"cell_capacity": 40}),
                       (Overflow.NONE, {}))
    _, info = capacity.run_growing(attempt, Capacities(max_points=1024, cell_capacity=16, contact_capacity=8))
    assert [(c.max_points, c.cell_capacity) for c in attempt.seen] == [(1024, 16), (4096, 32), (4096, 64)]
    assert info.capacities.cell_capacity == 4 * 16 and info.capacities.contact_capacity == 8
    assert info.flags == 0 and info.attempts == 3


FATAL_BITS = [bit for bit in Overflow if bit and bit & capacity.FATAL]


def test_index_range_and_a_full_view_grid_are_fatal():
    assert {Overflow.INDEX_RANGE, Overflow.VIEW_VOXELS_FULL} <= set(FATAL_BITS)
    assert not capacity.FATAL & (Overflow.CELL_CUT | Overflow.VOXELS_FULL | Overflow.CONTACTS_FULL)


@pytest.mark.parametrize("bit", FATAL_BITS, ids=lambda bit: bit.name)
def test_fatal_bits_raise_at_once_naming_the_bit(bit):
    attempt = Scripted((bit | Overflow.CELL_CUT, {}))
    with pytest.raises(CapacityError, match=rf"voxel grid: {bit.name} \("):
        capacity.run_growing(attempt, Capacities(cell_capacity=16), what="voxel grid")
    assert len(attempt.seen) == 1, "no capacity fixes it: no second run"


def test_a_capacity_at_its_limit_that_still_overflows_raises():
    attempt = Scripted((Overflow.CELL_CUT, {"cell_capacity": 1000}))
    with pytest.raises(CapacityError, match="zms: CELL_CUT at the largest capacities .*'cell_capacity': 64"):
        capacity.run_growing(attempt, Capacities(cell_capacity=16), limits={"cell_capacity": 64}, what="zms")
    # need 1000 -> 1024, capped at the limit 64 at once; 64 still overflows and cannot grow.
    assert [c.cell_capacity for c in attempt.seen] == [16, 64]


def test_overflow_on_every_attempt_raises_after_max_attempts():
    attempt = Scripted((Overflow.CONTACTS_FULL, {}))
    with pytest.raises(CapacityError, match="contacts: CONTACTS_FULL still set after 3 attempts"):
        capacity.run_growing(attempt, Capacities(contact_capacity=8), max_attempts=3, what="contacts")
    assert [c.contact_capacity for c in attempt.seen] == [8, 16, 32]


# ----------------------------------------------------------------------------- the scan pipeline

K = jaxzms.Intrinsics(120.0, 120.0, 31.5, 23.5, 64, 48)
DOWN = np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])  # optical frame looking straight down


def _sphere_depth(k, centre, radius):
    """(H, W) z-depth of a sphere (camera frame centre, metres) by ray intersection; 0: no hit."""
    v, u = np.mgrid[0:k.height, 0:k.width]
    d = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones(u.shape)], -1)  # z = 1: t is depth
    a, b, c = np.sum(d * d, -1), -2 * d @ centre, centre @ centre - radius**2
    disc = b * b - 4 * a * c
    return np.where(disc >= 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), 0.0).astype(np.float32)


@pytest.mark.slow
def test_scan_pipeline_started_at_capacity_one_grows_to_the_exact_zms(rng):
    """A ball sitting on the bench, seen from ~0.4 m above, through `run_scan_clouds` with
    cell_capacity 1: it grows (doubling on CELL_CUT) to the first power of two that holds the
    fullest slot of the cloud's cell grid, and the ZMS it returns is brute force's."""
    camera = np.array([0.4, 0.0, 0.45]) + rng.uniform(-0.02, 0.02, 3)
    ball = rng.uniform(0.04, 0.06)
    centre = np.array([0.4, 0.0, ball]) + np.append(rng.uniform(-0.01, 0.01, 2), 0)
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = DOWN, camera
    depth = _sphere_depth(K, DOWN.T @ (centre - camera), ball)
    voxel, radius = 0.005, 0.006
    out, info = pipeline.run_scan_clouds(depth[None, None], pose[None, None], voxel, radius,
                                         pipeline.CloudConfig(intrinsics=K), cell_capacity=1, max_attempts=8)
    n = int(out.count[0])
    pts = out.points[0][:n]
    assert n > 150 and np.all(np.abs(np.linalg.norm(pts - centre, axis=1) - ball) < voxel)
    fullest = int(neighbour_fullest(out.points[0], radius, out.valid[0])[0].max())
    assert fullest > 2, "the cloud must need more than one growth"
    assert info.capacities.cell_capacity == next_pow2(fullest)
    assert info.attempts == next_pow2(fullest).bit_length() > 1  # 1, 2, 4, ...: one run each
    assert not info.flags & Overflow.CELL_CUT
    shift, count = brute_zms(pts, radius)
    clear = ~ambiguous_balls(pts, radius)
    assert count.mean() > 3, "balls must hold neighbours"
    np.testing.assert_array_equal(out.zms.count[0][:n][clear], count[clear])
    np.testing.assert_allclose(out.zms.shift[0][:n][clear], shift[clear], atol=ZMS_ORACLE_ATOL)
    assert not (out.zms.flags[0] & Overflow.CELL_CUT).any()


BACKEND_COMPILES = []
"""Durations of the XLA backend compiles seen while `_counting` is on."""
_COUNTING = [False]


def _on_event(event: str, duration: float, **kwargs) -> None:
    if _COUNTING[0] and event == "/jax/core/compile/backend_compile_duration":
        BACKEND_COMPILES.append(duration)


def test_bucket_sizes_and_padding():
    assert [capacity.bucket_size(n) for n in (1, 256, 257, 4096, 4097, 5000, 6000, 6144, 6145)] == \
        [256, 256, 384, 4096, 6144, 6144, 6144, 6144, 8192]
    pts = np.arange(15, dtype=np.float32).reshape(5, 3)
    padded, valid = jaxzms.pad_to_bucket(pts, valid=np.array([1, 1, 0, 1, 1], bool))
    assert padded.shape == (256, 3) and np.isnan(padded[5:]).all()
    np.testing.assert_array_equal(padded[:5], pts)
    assert valid[:5].tolist() == [True, True, False, True, True] and not valid[5:].any()


def test_clouds_of_5000_and_5100_points_share_one_compile(rng):
    import jax

    jax.monitoring.register_event_duration_secs_listener(_on_event)
    first = rng.uniform(0, 0.1, (5000, 3)).astype(np.float32)
    second = rng.uniform(0, 0.1, (5100, 3)).astype(np.float32)
    jaxzms.zms(first, 0.01, cell_capacity=256)  # compiles (or loads) the kernel and pre-pass
    _COUNTING[0] = True
    try:
        rep = jaxzms.zms(second, 0.01, cell_capacity=256)
    finally:
        _COUNTING[0] = False
    assert BACKEND_COMPILES == [], f"{len(BACKEND_COMPILES)} compiles for a cloud of another size"
    _COUNTING[0] = True
    try:  # the listener does see compiles
        jax.jit(lambda x: x * 3 - 1)(np.ones(7, np.float32)).block_until_ready()
    finally:
        _COUNTING[0] = False
    assert len(BACKEND_COMPILES) == 1
    shift, count = brute_zms(second, 0.01)
    ok = ~ambiguous_balls(second, 0.01)
    assert rep.shift.shape == (5100, 3)
    np.testing.assert_array_equal(rep.count[ok], count[ok])
    assert np.abs(rep.shift[ok] - shift[ok]).max() <= ZMS_ORACLE_ATOL


def test_enable_compile_cache_writes_the_folder(tmp_path):
    import os
    import subprocess
    import sys

    folder = str(tmp_path / "xla")
    code = (f"import jax, jaxzms; print(jaxzms.enable_compile_cache({folder!r}, min_compile_time_s=0)); "
            "jax.jit(lambda x: x * 2 + 1)(jax.numpy.ones(3)).block_until_ready()")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert out.stdout.strip() == str(tmp_path / "xla")
    assert any((tmp_path / "xla").iterdir())
