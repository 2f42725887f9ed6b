"""jaxzms sweep: tidy rows, resumable after SIGKILL, sharded radii equal one device."""

import csv
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from jaxzms.cloud import shapes
from jaxzms.sweeps import zms_sweep
from oracles import ambiguous_balls, ball_zms
from tolerances import SWEEP_PERCENTILE_ATOL, SWEEP_ROW_RTOL, ZMS_ORACLE_ATOL

ARGS = ["--scenes", "cube", "soda_can", "--voxel-sizes", "0.003", "0.005", "--radii", "0.006", "0.012",
        "--resolution", "424x240"]


def _sweep(out, *extra, wait=True):
    cmd = [sys.executable, "-m", "jaxzms.cli", "sweep", *ARGS, "--out", str(out), *extra]
    if wait:
        return subprocess.run(cmd, capture_output=True, text=True, check=True)
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_zms_rows_match_the_oracle(rng):
    pts = shapes.sphere(4000, 0.05, seed=rng)
    rows, *_ = zms_sweep.zms_rows(pts, [0.01, 0.02])
    for row, r in zip(rows, [0.01, 0.02]):
        shift, count = ball_zms(pts, r)
        clear = ~ambiguous_balls(pts, r)
        assert row["radius_m"] == r and row["points"] == 4000
        assert abs(row["ball_mean"] - count[clear].mean()) < 0.05 * count.mean() + 1
        norm = np.linalg.norm(shift, axis=1)
        assert abs(row["zms_norm_mean_m"] - norm.mean()) < ZMS_ORACLE_ATOL
        for key, q in (("zms_norm_p50_m", 50), ("zms_norm_p95_m", 95), ("zms_norm_max_m", 100)):
            # A few balls are ambiguous.
            assert abs(row[key] - np.percentile(norm, q)) < SWEEP_PERCENTILE_ATOL, key
        assert row["ball_max"] >= count[clear].max()


def test_bad_scenes_and_values_are_refused_before_anything_is_written(tmp_path):
    with pytest.raises(ValueError, match="unknown scene"):
        zms_sweep.run_sweep(tmp_path / "s", zms_sweep.groups(("cube", "nope"), (0.004,)), (0.008,),
                            progress=False,
                            shared_capacity=True)
    assert not (tmp_path / "s").exists()
    for radii, leaves, match in (((0.0,), (0.004,), "radii"), ((float("nan"),), (0.004,), "radii"),
                                 ((0.008,), (-0.001,), "voxel sizes"), ((), (0.004,), "radii")):
        with pytest.raises(ValueError, match=match):
            zms_sweep.run_sweep(tmp_path / "s", zms_sweep.groups(("cube",), leaves), radii, progress=False)
    assert not (tmp_path / "s").exists()


@pytest.mark.slow
def test_shared_capacity_equals_per_scene_capacities(tmp_path):
    """One capacity for the whole sweep (the views' pixel count, compiled ahead while the
    scenes render) gives the same rows as capacities grown per scene, and the groups use the
    kernels compiled ahead (none compiles its own)."""
    todo = zms_sweep.groups(("cube",), (0.004, 0.006))
    out, stats = {}, {}
    for shared in (False, True):
        stats[shared] = zms_sweep.run_sweep(tmp_path / str(shared), todo, (0.008,), resolution=(424, 240),
                                        progress=False, shared_capacity=shared)
        out[shared] = _rows(tmp_path / str(shared) / "results.csv")
    assert len(out[True]) == len(out[False]) == 2
    assert {int(r["max_points"]) for r in out[True]} == {1 << 20}  # next_pow2(6 x 424 x 240)
    assert stats[True]["compile_ahead_s"] > 0 and "compile_ahead_s" not in stats[False]
    assert all(float(r["cloud_compile_s"]) == 0 and float(r["zms_compile_s"]) == 0 for r in out[True])
    for a, b in zip(out[False], out[True]):
        same = ("scene", "voxel_size_m", "radius_m", "points")
        assert [a[k] for k in same] == [b[k] for k in same]
        for key in ("ball_mean", "zms_norm_mean_m", "zms_norm_p95_m", "zms_norm_max_m"):
            assert abs(float(a[key]) - float(b[key])) <= SWEEP_ROW_RTOL * max(1.0, abs(float(a[key]))), key


@pytest.mark.slow
def test_sweep_is_tidy_and_resumes_after_sigkill(tmp_path):
    ref = tmp_path / "ref"
    _sweep(ref)
    rows = _rows(ref / "results.csv")
    assert len(rows) == 2 * 2 * 2  # scenes x voxel sizes x radii
    assert {r["scene"] for r in rows} == {"cube", "soda_can"}
    # Kill a second sweep once its first group is on disk, then resume it.
    out = tmp_path / "run"
    proc = _sweep(out, wait=False)
    groups_dir = out / "groups"
    deadline = time.time() + 300
    while time.time() < deadline and not (groups_dir.exists() and any(groups_dir.glob("*.csv"))):
        time.sleep(0.2)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = {p.name: p.read_bytes() for p in (out / "groups").glob("*.csv")}
    assert 1 <= len(finished) < 4
    assert not list((out / "groups").glob(".*.tmp"))  # no torn group file counts as done
    res = _sweep(out)
    assert f"{4 - len(finished)} groups computed, {len(finished)} already done" in res.stderr + res.stdout
    for name, data in finished.items():  # finished groups were not recomputed
        assert (out / "groups" / name).read_bytes() == data
    again = _rows(out / "results.csv")
    keep = ["scene", "voxel_size_m", "radius_m", "points", "ball_mean", "zms_norm_mean_m", "zms_norm_max_m"]
    assert [[r[k] for k in keep] for r in again] == [[r[k] for k in keep] for r in rows]


@pytest.mark.slow
def test_sharded_radii_equal_single_device(tmp_path):
    code = textwrap.dedent("""
        import numpy as np, jax
        from jaxzms.cloud import shapes
        from jaxzms.sweeps import zms_sweep
        pts = shapes.sphere(3000, 0.05, seed=5)
        rows, *_ = zms_sweep.zms_rows(pts, [0.004, 0.008, 0.012, 0.016])
        print(jax.device_count(), repr([r["zms_norm_mean_m"] for r in rows]),
              repr([r["ball_mean"] for r in rows]))
    """)
    outs = []
    for n in (1, 4):
        env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={n}", JAX_PLATFORMS="cpu")
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                             check=True)
        outs.append(res.stdout.split(" ", 1))
    assert outs[0][0] == "1" and outs[1][0] == "4"
    assert outs[0][1] == outs[1][1]
