"""`jaxzms trial-sweep`: grasp success over LoCoMo's voxel size x rho, tidy and resumable."""

import csv

import pytest

from jaxzms import cli


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_trial_sweep_rows_add_up_and_a_rerun_computes_nothing(tmp_path, rng):
    out = tmp_path / "ts"
    radii = sorted(rng.choice([0.012, 0.016, 0.02], 2, replace=False).tolist())
    argv = ["trial-sweep", "--scenes", "cube", "--voxel-sizes", "0.004", "--radii", *map(str, radii),
            "--top-k", "2", "--trials-per-grasp", "1", "--out", str(out)]
    cli.main(argv)
    rows = _rows(out / "results.csv")
    assert [float(r["radius_m"]) for r in rows] == radii and {r["scene"] for r in rows} == {"cube"}
    for r in rows:
        trials = int(r["trials"])
        assert trials == int(r["grasps"]) * int(r["trials_per_grasp"]) and 0 < trials <= 2
        failed = sum(int(r[f]) for f in ("collision", "empty", "slip", "drop"))
        assert round(float(r["success_at_k"]) * trials) == trials - failed
        assert int(r["feasible"]) >= int(r["grasps"])
    groups = sorted((out / "groups").glob("*.csv"))
    stamps = [p.stat().st_mtime_ns for p in groups]
    assert len(groups) == 2
    cli.main(argv)  # everything is on disk: nothing is computed or rewritten
    assert [p.stat().st_mtime_ns for p in groups] == stamps
    assert _rows(out / "results.csv") == rows


@pytest.mark.slow
def test_trial_sweep_on_ray_equals_a_straight_run(tmp_path):
    """Trials split by scene across two Ray workers: the same rows (timings apart) and files."""
    pytest.importorskip("ray")
    argv = ["trial-sweep", "--scenes", "cube", "soda_can", "--voxel-sizes", "0.004", "--radii", "0.016",
            "--top-k", "2", "--trials-per-grasp", "1"]
    cli.main([*argv, "--out", str(tmp_path / "straight")])
    cli.main([*argv, "--out", str(tmp_path / "ray"), "--ray", "local:2"])
    timing = {"rank_s", "physics_s"}
    straight, ray = (_rows(tmp_path / name / "results.csv") for name in ("straight", "ray"))
    assert len(straight) == 2
    assert [{k: v for k, v in r.items() if k not in timing} for r in ray] == \
        [{k: v for k, v in r.items() if k not in timing} for r in straight]
