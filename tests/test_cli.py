"""The jaxzms command line: --help, demo, zms, voxel, and clear errors."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from jaxzms import cli, io
from jaxzms.cloud import shapes
from oracles import ambiguous_balls, ball_zms
from tolerances import ZMS_ORACLE_ATOL


def test_help_lists_every_subcommand():
    out = subprocess.run([sys.executable, "-m", "jaxzms.cli", "--help"], capture_output=True, text=True,
                         check=True)
    for name in cli.SUBCOMMANDS:
        assert name in out.stdout
    out = subprocess.run([sys.executable, "-m", "jaxzms.cli", "zms", "--help"], capture_output=True,
                         text=True, check=True)
    assert "--radius" in out.stdout and "--voxel-size" in out.stdout


def test_demo_writes_consistent_outputs(tmp_path):
    cli.main(["demo", "--out", str(tmp_path), "--voxel-size", "0.004", "--radius", "0.012"])
    summary = json.loads((tmp_path / "summary.json").read_text())
    cloud = io.read_pcd(tmp_path / "cloud.pcd")
    n = summary["points_after_stage"]["voxel"]
    assert len(cloud) == n == summary["zms"]["points"] > 100
    assert summary["points_after_stage"]["input"] > n
    shift = io.read_zms_array(tmp_path / "zms_array.txt")
    ref_shift, ref_count = ball_zms(cloud, 0.012)
    clear = ~ambiguous_balls(cloud, 0.012)
    np.testing.assert_allclose(shift[clear], ref_shift[clear], atol=ZMS_ORACLE_ATOL)
    npz = np.load(tmp_path / "results.npz")
    np.testing.assert_array_equal(npz["count"][clear], ref_count[clear])
    np.testing.assert_array_equal(npz["shift"], shift.astype(np.float32))
    balls = summary["zms"]["ball_count"]  # over the points, each ball holding at least itself
    assert balls["min"] == int(npz["count"].min()) >= 1 and balls["max"] == int(npz["count"].max())
    zm = io.read_pcd_fields(tmp_path / "zm_cloud.pcd")
    assert len(zm["x"]) == 2 * n
    zm_points = np.stack([zm["x"], zm["y"], zm["z"]], 1)[n:]
    np.testing.assert_allclose(zm_points[clear], (cloud + ref_shift)[clear], atol=ZMS_ORACLE_ATOL)
    assert (tmp_path / "zms_demo.pcd").exists()


def test_zms_and_voxel_on_a_user_file(tmp_path):
    pts = shapes.sphere(3000, 0.05, seed=3)
    io.write_ply(tmp_path / "ball.ply", pts)
    cli.main(["voxel", str(tmp_path / "ball.ply"), "--out", str(tmp_path / "down.pcd"),
              "--voxel-size", "0.005"])
    down = io.read_pcd(tmp_path / "down.pcd")
    assert 100 < len(down) < 3000
    cli.main(["zms", str(tmp_path / "down.pcd"), "--out", str(tmp_path / "z"), "--radius", "0.02"])
    clear = ~ambiguous_balls(down, 0.02)
    got = io.read_zms_array(tmp_path / "z" / "zms_array.txt")
    np.testing.assert_allclose(got[clear], ball_zms(down, 0.02)[0][clear], atol=ZMS_ORACLE_ATOL)


def test_errors_are_clear(tmp_path):
    with pytest.raises(SystemExit, match="no such PCD file"):
        cli.main(["zms", str(tmp_path / "missing.pcd")])
    (tmp_path / "bad.pcd").write_text("VERSION 0.7\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\n"
                                      "DATA ascii\n0 0 0\n")
    with pytest.raises(SystemExit, match="line 3: SIZE has 2 entries"):
        cli.main(["voxel", str(tmp_path / "bad.pcd"), "--out", str(tmp_path / "o.pcd")])


@pytest.mark.parametrize("argv, match", [
    (["zms", "{ball}", "--radius", "0"], "radius must be finite and > 0"),
    (["zms", "{ball}", "--radius", "nan"], "radius must be finite and > 0"),
    (["zms", "{ball}", "--voxel-size", "-0.001"],
     "--voxel-size \\(0: no voxel grid\\) must be finite and >= 0"),
    (["voxel", "{ball}", "--out", "{tmp}/o.pcd", "--voxel-size", "-1"], "voxel_size must be finite and > 0"),
    (["scan", "--voxel-size", "0"], "voxel_size must be finite and > 0"),
    (["scan", "--radius", "-0.008"], "radius must be finite and > 0"),
    (["scan", "--worlds", "0"], "--worlds must be a positive int"),
    (["scan", "--near", "-1"], "near cut-off"),
    (["scan", "--noise-px", "nan"], "noise_px must be finite"),
    (["scan", "--depth-unit", "-0.001"], "--depth-unit must be finite and >= 0"),
    (["grasp", "{ball}", "--top-k", "0"], "top_k must be a positive int"),
    (["grasp", "{ball}", "--min-separation", "-1"], "min_separation must be finite and >= 0"),
    (["sweep", "--radii", "0"], "radii must be finite and > 0"),
    (["sweep", "--scenes", "nope"], "unknown scene"),
])
def test_bad_numbers_are_refused_before_any_work(tmp_path, capsys, argv, match):
    """Parameters the kernels see traced (so cannot check) are checked up front, with the flag
    (by the config classes as tyro builds them, or by the command)."""
    ball = tmp_path / "ball.ply"
    io.write_ply(ball, shapes.sphere(500, 0.05, seed=1))
    argv = [a.format(ball=ball, tmp=tmp_path) for a in argv]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "out")]
    with pytest.raises(SystemExit) as exit_:
        cli.main(argv)
    assert exit_.value.code not in (0, None)
    # tyro draws its message in a box: strip the frame and the line breaks before matching.
    said = re.sub(r"[\u2500-\u257f\s]+", " ", f"{exit_.value.code} {capsys.readouterr().err}")
    assert re.search(match, said), said
    assert not (tmp_path / "out").exists()
