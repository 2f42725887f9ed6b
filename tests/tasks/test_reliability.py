"""Nothing lost, nothing silent (issue 20): output folders complete or refused (a writer killed
by SIGKILL mid-write), file modes, bad input that must fail loudly, traced bad parameters that
must flag, PLY / PCD reading, temporary files and quiet optional backends.

Each test names the case of the issue's table it covers.
"""

import json
import os
import signal
import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxzms
from jaxzms import cli, io
from jaxzms.cloud import outputs, shapes
from jaxzms.cloud.capacity import FATAL
from jaxzms.cloud.drivers import ZmsReport
from jaxzms.io import captures, folders
from jaxzms.kernels.normals import estimate_normals
from jaxzms.kernels.overflow import INEXACT, Overflow
from jaxzms.viewer import app as viewer
from oracles import ambiguous_balls, ball_zms
from tolerances import ZMS_ORACLE_ATOL

KILL_WAIT_S = 120
"""Longest wait for a killed writer to reach its pause (imports on a busy 2-core machine)."""

ENV = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONPATH": str(Path(__file__).resolve().parents[1])}


def _report(points: np.ndarray, radius: float = 0.01) -> ZmsReport:
    """A ZmsReport of made-up (finite) numbers: the writers only store them."""
    n = len(points)
    shift = np.full((n, 3), 1e-4, np.float32)
    return ZmsReport(shift, points + shift, np.ones(n, np.int32), np.ones(n, bool), radius, 16, 1)


def _write(folder: Path, points: np.ndarray, run: str) -> None:
    outputs.write_zms_outputs(folder, points, _report(points), {"run": run})


def _run_of(folder: Path) -> str:
    return json.loads((folder / folders.SUMMARY).read_text())["run"]


# ----------------------------------------------------------------------------- killed writers

WRITER = textwrap.dedent(r'''
    """A writer that pauses at `where` (after signalling `ready`) so the test can SIGKILL it."""
    import os, shutil, sys, time
    from pathlib import Path
    import numpy as np
    target, ready, where, points = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3], sys.argv[4]

    def pause():
        ready.write_text("paused")
        time.sleep(600)

    def after(module, name, when=lambda *a, **k: True):
        real = getattr(module, name)
        def patched(*a, **k):
            out = real(*a, **k)
            if when(*a, **k):
                pause()
            return out
        setattr(module, name, patched)

    from jaxzms import io
    from jaxzms.cloud import outputs
    if where.startswith("in_place"):  # a folder that cannot be swapped, as a mount point
        real_ismount = os.path.ismount
        os.path.ismount = lambda p: Path(p) == target or real_ismount(p)
    if where == "cloud":
        after(io, "write_pcd")
    elif where == "npz":
        after(io, "write_npz")
    elif where == "summary":
        after(outputs, "write_json")
    elif where == "swapped":  # the new folder in place, the old one being deleted
        after(shutil, "rmtree", lambda p, **k: ".jaxzms-" in str(p))
    elif where == "in_place_staged":
        after(io, "write_npz")
    elif where == "in_place_commit":  # the marker protocol halfway: summary gone, files moving
        after(os, "replace", lambda src, dst: Path(dst) == target / "zm_cloud.pcd")
    if points == "cli":
        from jaxzms import cli
        cli.main(["zms", sys.argv[5], "--out", str(target), "--radius", "0.02"])
    else:
        from jaxzms.cloud.drivers import ZmsReport
        p = np.load(points)
        s = np.full(p.shape, 1e-4, np.float32)
        report = ZmsReport(s, p + s, np.ones(len(p), np.int32), np.ones(len(p), bool), 0.01, 16, 1)
        outputs.write_zms_outputs(target, p, report, {"run": "new"})
    ready.write_text("finished")
''')


def _kill_mid_write(tmp_path: Path, target: Path, where: str, *extra: str) -> str:
    """Run WRITER into `target`, SIGKILL it at its pause; returns what it reached."""
    script, ready = tmp_path / "writer.py", tmp_path / "ready"
    script.write_text(WRITER)
    ready.unlink(missing_ok=True)
    proc = subprocess.Popen([sys.executable, str(script), str(target), str(ready), where, *extra], env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + KILL_WAIT_S
        while not ready.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert ready.exists(), f"the writer never paused: {proc.stderr.read().decode()[-2000:]}"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(30)
        assert proc.returncode == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
    return ready.read_text()


@pytest.mark.parametrize("where", ["cloud", "summary", "swapped", "in_place_staged", "in_place_commit"])
def test_a_writer_killed_mid_write_leaves_a_whole_folder_or_one_readers_refuse(rng, tmp_path, where):
    """`jaxzms scan` killed (-9) while writing: the folder is the old one whole (or the new one
    whole), or readers refuse it; never the new cloud beside the old summary."""
    target = tmp_path / "out"
    old = rng.normal(0, 0.1, (300, 3)).astype(np.float32)
    new = rng.normal(0, 0.1, (400, 3)).astype(np.float32)
    _write(target, old, "old")
    np.save(tmp_path / "new.npy", new)
    assert _kill_mid_write(tmp_path, target, where, str(tmp_path / "new.npy")) == "paused"
    if where == "in_place_commit":
        for read in (viewer.load_source, io.read_cloud, lambda t: io.read_cloud(t / "cloud.pcd")):
            with pytest.raises(ValueError, match="incomplete output folder"):
                read(target)
        with pytest.raises(SystemExit, match="incomplete output folder"):
            cli.main(["grasp", str(target), "--out", str(tmp_path / "g")])
        assert not (tmp_path / "g").exists()
    else:
        run = _run_of(target)
        assert run == ("new" if where == "swapped" else "old")
        np.testing.assert_array_equal(viewer.load_source(target).points, new if run == "new" else old)
        np.testing.assert_array_equal(io.read_cloud(target / "cloud.pcd"), new if run == "new" else old)
        assert len(io.read_zms_array(target / "zms_array.txt")) == len(new if run == "new" else old)
        assert folders.incomplete_reason(target) is None
    # The next write repairs it and sweeps away what the killed one left.
    _write(target, new, "again")
    assert _run_of(target) == "again"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []
    assert sorted(p.name for p in target.iterdir()) == sorted(folders.OUTPUT_FILES - {"zms_demo.pcd"})


def test_jaxzms_zms_killed_mid_write_keeps_the_old_folder(rng, tmp_path):
    """The same through the command line: `jaxzms zms` SIGKILLed while writing results.npz."""
    target = tmp_path / "out"
    old = rng.normal(0, 0.1, (300, 3)).astype(np.float32)
    _write(target, old, "old")
    source = io.write_pcd(tmp_path / "in.pcd", shapes.sphere(1500, 0.05, seed=rng))
    # "npz" in the writer patches io.write_npz, which _process's write reaches last.
    assert _kill_mid_write(tmp_path, target, "npz", "cli", str(source)) == "paused"
    assert _run_of(target) == "old"
    np.testing.assert_array_equal(viewer.load_source(target).points, old)


@pytest.mark.parametrize("how", ["rename", "in_place"])
def test_folders_are_replaced_whole_without_renameat2_too(rng, tmp_path, monkeypatch, how):
    """Where the kernel cannot swap two folders (no renameat2: macOS, some filesystems), or the
    folder cannot be swapped at all (a mount point): the same result, no litter."""
    target = tmp_path / "out"
    _write(target, rng.normal(0, 0.1, (30, 3)).astype(np.float32), "old")
    (target / "zms_demo.pcd").write_bytes(b"stale")  # the old run's: must not survive
    monkeypatch.setattr(folders, "exchange", lambda a, b: False)
    new = rng.normal(0, 0.1, (20, 3)).astype(np.float32)
    if how == "in_place":
        with folders.staged_folder(target, in_place=True) as staging:
            assert staging.parent == target
            outputs.write_zms_outputs(staging, new, _report(new), {"run": "new"})
    else:
        _write(target, new, "new")
    assert _run_of(target) == "new" and [p.name for p in tmp_path.iterdir()] == ["out"]
    np.testing.assert_array_equal(io.read_cloud(target), new)
    assert sorted(p.name for p in target.iterdir()) == sorted(folders.OUTPUT_FILES - {"zms_demo.pcd"})


def test_an_error_mid_write_leaves_the_old_folder_and_no_litter(rng, tmp_path, monkeypatch):
    target = tmp_path / "out"
    old = rng.normal(0, 0.1, (50, 3)).astype(np.float32)
    _write(target, old, "old")

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(io, "write_npz", broken)
    with pytest.raises(OSError, match="No space left"):
        _write(target, old[:10], "new")
    assert _run_of(target) == "old" and [p.name for p in tmp_path.iterdir()] == ["out"]


def test_readers_refuse_incomplete_folders(rng, tmp_path):
    pts = rng.normal(0, 0.1, (100, 3)).astype(np.float32)
    bare = tmp_path / "bare"  # what an older jaxzms killed mid-write left: outputs, no summary
    bare.mkdir()
    io.write_pcd(bare / "cloud.pcd", pts)
    io.write_zms_array(bare / "zms_array.txt", np.zeros((100, 3)))
    listed = tmp_path / "listed"  # a summary whose files are not all there
    _write(listed, pts, "x")
    (listed / "zm_cloud.pcd").unlink()
    torn = tmp_path / "torn"  # an atomic write's leftover
    _write(torn, pts, "x")
    (torn / ".zms_array.txt.abc123.tmp").write_text("0 0")
    cases = ((bare, "no summary.json"), (listed, "lists zm_cloud.pcd"), (torn, "interrupted write"))
    for folder, match in cases:
        for read in (viewer.load_source, io.read_cloud, lambda f: io.read_cloud(f / "cloud.pcd")):
            with pytest.raises(ValueError, match=match):
                read(folder)
        with pytest.raises(SystemExit, match="incomplete output folder"):
            cli.main(["zms", str(folder / "cloud.pcd"), "--out", str(tmp_path / "z")])
    user = tmp_path / "user"  # a user's own cloud in a folder: read as it is
    user.mkdir()
    io.write_pcd(user / "cloud.pcd", pts)
    np.testing.assert_array_equal(viewer.load_source(user).points, pts)


def test_a_multi_world_folder_is_written_whole_and_named(rng, tmp_path):
    pts = rng.normal(0, 0.1, (40, 3)).astype(np.float32)
    with folders.staged_folder(tmp_path / "scan") as staging:
        for w in range(2):
            _write(staging / f"world_{w:03d}", pts, f"w{w}")
        outputs.write_worlds_summary(staging, ["world_000", "world_001"])
        assert not (tmp_path / "scan").exists()  # nothing in place until the end
    assert folders.incomplete_reason(tmp_path / "scan") is None
    with pytest.raises(ValueError, match="holds 2 worlds"):
        io.read_cloud(tmp_path / "scan")
    np.testing.assert_array_equal(io.read_cloud(tmp_path / "scan" / "world_001"), pts)


def test_a_folder_holding_other_files_is_never_replaced(rng, tmp_path):
    ball = io.write_pcd(tmp_path / "ball.pcd", shapes.sphere(300, 0.05, seed=rng))
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    with pytest.raises(SystemExit, match="will not replace a folder .*notes.txt"):
        cli.main(["zms", str(ball), "--out", str(tmp_path / "mine"), "--radius", "0.02"])
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"
    with pytest.raises(SystemExit, match="exists and is not a folder"):
        cli.main(["zms", str(ball), "--out", str(ball), "--radius", "0.02"])
    with pytest.raises(SystemExit, match="--export-views .* must be separate folders"):
        cli.main(["scan", "--export-views", str(tmp_path / "s" / "views"), "--out", str(tmp_path / "s")])


# ----------------------------------------------------------------------------- file modes

@pytest.mark.parametrize("mask", [0o022, 0o027])
def test_files_get_the_umask_mode_not_0600(rng, tmp_path, mask):
    old = os.umask(mask)
    try:
        pts = rng.normal(0, 0.1, (20, 3)).astype(np.float32)
        _write(tmp_path / "out", pts, "x")
        paths = [io.write_ply(tmp_path / "c.ply", pts), io.write_pcd(tmp_path / "c.pcd", pts),
                 io.atomic.write_json(tmp_path / "c.json", {}), *(tmp_path / "out").iterdir()]
        for p in paths:
            assert p.stat().st_mode & 0o777 == 0o666 & ~mask, p
        assert (tmp_path / "out").stat().st_mode & 0o777 == 0o777 & ~mask
    finally:
        os.umask(old)


# ----------------------------------------------------------------------------- bad input

def test_zms_drops_nan_rows_and_says_so(rng, tmp_path, capsys):
    """`zms` on a cloud with NaN / inf rows: they are kept out of every file and statistic."""
    pts = shapes.sphere(int(rng.integers(1500, 2000)), 0.05, seed=rng).astype(np.float32)
    bad = rng.choice(len(pts), int(rng.integers(50, 120)), replace=False)
    raw = pts.copy()
    raw[bad[: len(bad) // 2]] = np.nan
    raw[bad[len(bad) // 2:], int(rng.integers(3))] = np.inf
    cli.main(["zms", str(io.write_pcd(tmp_path / "nan.pcd", raw)), "--out", str(tmp_path / "z"),
              "--radius", "0.02"])
    assert f"dropped {len(bad)} of {len(pts):,} rows" in capsys.readouterr().err.replace("\n", " ")
    good = np.delete(pts, bad, axis=0)
    z = tmp_path / "z"
    summary = json.loads((z / "summary.json").read_text())
    assert summary["points_after_stage"] == {"input": len(pts), "finite": len(good), "voxel": len(good)}
    assert summary["points_dropped"] == {"invalid": len(bad)} and summary["zms"]["points"] == len(good)
    np.testing.assert_array_equal(io.read_pcd(z / "cloud.pcd"), good)
    shift = io.read_zms_array(z / "zms_array.txt")
    ref, _ = ball_zms(good, 0.02)
    clear = ~ambiguous_balls(good, 0.02)
    np.testing.assert_allclose(shift[clear], ref[clear], atol=ZMS_ORACLE_ATOL)
    mean = np.linalg.norm(shift, axis=1).mean()
    assert np.abs(summary["zms"]["zms_norm_m"]["mean"] - mean) < ZMS_ORACLE_ATOL
    zm = io.read_pcd(z / "zm_cloud.pcd")
    assert len(zm) == 2 * len(good) and not np.any(np.all(zm == 0, axis=1))


def test_a_voxel_size_beyond_int32_is_an_error_naming_the_flag(rng, tmp_path):
    ball = io.write_pcd(tmp_path / "ball.pcd", shapes.sphere(300, 0.05, center=(0.4, 0, 0.1),
                                                                    seed=rng))
    for argv in (["zms", str(ball), "--out", str(tmp_path / "z"), "--voxel-size", "1e-12"],
                 ["voxel", str(ball), "--out", str(tmp_path / "v.pcd"), "--voxel-size", "1e-12"]):
        with pytest.raises(SystemExit, match="--voxel-size 1e-12: .*INDEX_RANGE") as err:
            cli.main(argv)
        assert err.value.code not in (0, None)
    assert not (tmp_path / "z").exists() and not (tmp_path / "v.pcd").exists()


@pytest.mark.parametrize("rows, match", [(0, "it is empty"), (7, "all 7 rows have NaN or inf")])
def test_an_empty_cloud_is_an_error(tmp_path, rows, match):
    path = io.write_pcd(tmp_path / "e.pcd", np.full((rows, 3), np.nan, np.float32))
    for command, out in (("zms", "z"), ("voxel", "v.pcd")):
        with pytest.raises(SystemExit, match=match):
            cli.main([command, str(path), "--out", str(tmp_path / out)])
        assert not (tmp_path / out).exists()


K = {"fx": 60.0, "fy": 60.0, "cx": 31.5, "cy": 23.5, "width": 64, "height": 48}
DOWN = np.array([[1.0, 0, 0, 0.4], [0, -1, 0, 0], [0, 0, -1, 0.5], [0, 0, 0, 1]])
"""A camera 0.5 m above base_link's (0.4, 0, 0), looking straight down."""


def _capture(tmp_path: Path, rng, pose=DOWN, scale=0.001) -> list[str]:
    """Two 16-bit depth PNGs (millimetres) of the bench 0.45 m below the camera, some pixels
    without a return and some beyond the far limit; intrinsics and poses files."""
    from PIL import Image

    files = []
    for v in range(2):
        mm = np.full((K["height"], K["width"]), 450 + v, np.uint16)
        mm[rng.random(mm.shape) < 0.2] = 0
        mm[rng.random(mm.shape) < 0.1] = 20000  # 20 m: beyond --far
        Image.fromarray(mm).save(tmp_path / f"view_{v + 1:02d}.png")
        files.append(str(tmp_path / f"view_{v + 1:02d}.png"))
    (tmp_path / "k.json").write_text(json.dumps({**K, "depth_scale": scale}))
    (tmp_path / "poses.json").write_text(json.dumps({"poses": [pose.tolist()] * 2}))
    return ["--depth", *files, "--intrinsics", str(tmp_path / "k.json"),
            "--poses", str(tmp_path / "poses.json")]


def test_cloud_summary_says_which_stage_dropped_how_many(rng, tmp_path):
    from PIL import Image

    cli.main(["cloud", *_capture(tmp_path, rng), "--voxel-size", "0.004", "--radius", "0.02",
              "--out", str(tmp_path / "c")])
    s = json.loads((tmp_path / "c" / "summary.json").read_text())
    after, dropped, inputs = s["points_after_stage"], s["points_dropped"], s["input"]
    depth = np.stack([np.asarray(Image.open(tmp_path / f"view_0{v}.png")) for v in (1, 2)])
    assert inputs == {"pixels": depth.size, "returns": int((depth > 0).sum())}
    assert dropped["no_return"] == int((depth == 0).sum())
    assert dropped["near_far"] == int((depth == 20000).sum())
    assert after["depth"] == int(((depth > 0) & (depth < 20000)).sum()) > 0
    assert dropped["z_crop"] == after["depth"] - after["z_crop"] and after["voxel"] > 0
    assert s["parameters"]["depth_scale"] == 0.001


@pytest.mark.parametrize("case, match", [
    ("scale", r"no points left after the near/far cut-off \[0.2, 10\] m: .*median 45\d m\): depth_scale 1 "),
    ("z", r"no points left after the z crop \[0.002, 1\] m"),
    ("x", r"no points left after the x crop \[0.09, 1.5\] m"),
    ("clouds", "no points: the clouds have no finite points"),
])
def test_a_cloud_with_nothing_left_names_the_stage(rng, tmp_path, case, match):
    """`cloud --depth-scale 1` on millimetre PNGs (and the other stages that can leave nothing):
    a non-zero exit that says why, and no output folder."""
    if case == "clouds":
        bad = io.write_pcd(tmp_path / "nan.pcd", np.full((5, 3), np.nan, np.float32))
        argv = ["cloud", "--clouds", str(bad)]
    else:
        pose = DOWN.copy()
        pose[2, 3] += {"scale": 0.0, "z": 3.0, "x": 0.0}[case]
        pose[0, 3] += {"scale": 0.0, "z": 0.0, "x": -2.0}[case]
        argv = ["cloud", *_capture(tmp_path, rng, pose), *(["--depth-scale", "1"] if case == "scale" else [])]
    with pytest.raises(SystemExit, match=match) as err:
        cli.main([*argv, "--voxel-size", "0.004", "--radius", "0.02", "--out", str(tmp_path / "c")])
    assert err.value.code not in (0, None) and not (tmp_path / "c").exists()


def test_malformed_poses_and_grasps_json_name_the_file_and_line(rng, tmp_path):
    bad = tmp_path / "bad_poses.json"
    bad.write_text('{"poses": [\n  [1, 0, 0, 0],\n  oops\n]}')
    with pytest.raises(ValueError, match=r"poses.json: line 3 column 3: not valid JSON"):
        captures.read_poses(bad)
    with pytest.raises(SystemExit, match=r"poses.json: line 3 column 3"):
        cli.main(["cloud", *_capture(tmp_path, rng)[:-1], str(bad), "--out", str(tmp_path / "c")])
    bad.write_text('{"poses": [[1, 2], "x"]}')
    with pytest.raises(ValueError, match="bad_poses.json pose 0: a pose is 16 numbers"):
        captures.read_poses(bad)
    grasps = tmp_path / "grasps.json"
    grasps.write_text('{\n "gripper": {}\n "grasps": []}')
    with pytest.raises(ValueError, match=r"grasps.json: line 3 column 2: not valid JSON"):
        jaxzms.grasping.load_grasps(grasps)
    cloud = io.write_pcd(tmp_path / "c.pcd", rng.normal(0, 0.1, (30, 3)))
    with pytest.raises(SystemExit, match=r"grasps.json: line 3 column 2"):
        cli.main(["view", str(cloud), "--grasps", str(grasps)])
    grasps.write_text('{"grasps": []}')
    with pytest.raises(ValueError, match="grasps.json: not a jaxzms grasps.json: no 'gripper' field"):
        jaxzms.grasping.load_grasps(grasps)
    joints = tmp_path / "joints.csv"
    joints.write_text("a,b,c,d,e,f\n0,0,0,0,0,0\n0,0,x,0,0,0\n")
    with pytest.raises(ValueError, match="joints.csv line 3: joint angles must be numbers"):
        captures.read_joints(joints)


def test_view_of_a_missing_folder_says_so(tmp_path):
    for command in ("view", "grasp"):
        with pytest.raises(SystemExit, match=f"no such file or folder: {tmp_path / 'nope'}"):
            cli.main([command, str(tmp_path / "nope")])


# ----------------------------------------------------------------------------- kernels under jit

def _flags(code) -> int:
    return int(np.bitwise_or.reduce(np.ravel(np.asarray(code))))


BAD_PARAMETERS = (-0.004, 0.0, float("nan"), float("inf"), -float("inf"))


def test_traced_bad_parameters_give_nan_and_a_flag(rng):
    """Kernels under jit with leaf < 0, rho < 0, NaN: NaN outputs and INVALID_PARAMETER, never a
    plausible result; the good parameter of the same vmapped batch is unaffected."""
    pts = rng.uniform(0, 0.05, (256, 3)).astype(np.float32)
    values = jnp.array((0.01, *BAD_PARAMETERS), jnp.float32)
    vox = jax.jit(jax.vmap(lambda leaf: jaxzms.voxel_down_sample(pts, leaf)))(values)
    zms = jax.jit(jax.vmap(lambda r: jaxzms.zero_moment_shift(pts, r, cell_capacity=64)))(values)
    nrm = jax.jit(jax.vmap(lambda r: estimate_normals(pts, r, cell_capacity=64)))(values)
    good_vox = jax.jit(jaxzms.voxel_down_sample)(pts, 0.01)
    good_zms = jax.jit(jaxzms.zero_moment_shift, static_argnames="cell_capacity")(pts, 0.01, cell_capacity=64)
    np.testing.assert_array_equal(np.asarray(vox.points[0]), np.asarray(good_vox.points))
    np.testing.assert_array_equal(np.asarray(zms.shift[0]), np.asarray(good_zms.shift))
    assert _flags(vox.flags[0]) == _flags(good_vox.flags) and _flags(zms.flags[0]) == _flags(good_zms.flags)
    for k in range(1, len(values)):
        assert int(vox.flags[k]) == Overflow.INVALID_PARAMETER and bool(vox.overflow[k])
        assert np.isnan(np.asarray(vox.points[k])).all()
        for res, out in ((zms, zms.shift), (nrm, nrm.normal)):
            assert (np.asarray(res.flags[k]) == Overflow.INVALID_PARAMETER).all()
            assert np.asarray(res.overflow[k]).all() and np.isnan(np.asarray(out[k])).all()
        assert np.isnan(np.asarray(zms.moment[k])).all() and np.isnan(np.asarray(nrm.curvature[k])).all()
    assert Overflow.INVALID_PARAMETER & INEXACT and Overflow.INVALID_PARAMETER & FATAL
    for bad in BAD_PARAMETERS:  # concrete values: refused up front, as before
        for kernel in (jaxzms.voxel_down_sample, jaxzms.zero_moment_shift, estimate_normals):
            with pytest.raises(ValueError, match="must be finite and > 0"):
                kernel(pts, bad)


def test_kernels_take_python_lists(rng):
    """Kernels given a Python list: accepted as `jaxzms.zms` accepts array-likes (here inside jit,
    as a constant, so the test compiles once), and a ragged one is a one-line error."""
    pts = rng.uniform(0, 0.05, (64, 3))
    listed, valid = pts.tolist(), [True] * 63 + [False]
    arr = pts.astype(np.float32)
    got = jax.jit(lambda: (jaxzms.voxel_down_sample(listed, 0.01).points,
                           jaxzms.zero_moment_shift(listed, 0.02, valid=valid).shift,
                           estimate_normals(listed, 0.03).normal))()
    ref = jax.jit(lambda: (jaxzms.voxel_down_sample(arr, 0.01).points,
                           jaxzms.zero_moment_shift(arr, 0.02, valid=np.array(valid)).shift,
                           estimate_normals(arr, 0.03).normal))()
    for a, b in zip(got, ref):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert int(jaxzms.voxel_down_sample([[0, 0, 0], [1, 0, 0]], 0.5).count) == 2  # ints: as floats
    for bad in ([[0, 0, 0], [1, 0]], [["a", "b", "c"]], [[0, 0]]):
        with pytest.raises(ValueError) as err:
            jaxzms.voxel_down_sample(bad, 0.1)
        assert "\n" not in str(err.value) and len(str(err.value)) < 200 and "points" in str(err.value)


# ----------------------------------------------------------------------------- PLY and PCD reading

def test_ply_with_faces_first_and_our_empty_ascii_ply_read(rng, tmp_path):
    pts = rng.normal(0, 0.1, (int(rng.integers(5, 50)), 3)).astype(np.float32)
    head = ("ply\nformat binary_little_endian 1.0\ncomment faces first, as some exporters do\n"
            "element face 1\nproperty list uchar int vertex_indices\n"
            f"element vertex {len(pts)}\nproperty float x\nproperty float y\nproperty float z\nend_header\n")
    body = bytes([3]) + np.array([0, 1, 2], "<i4").tobytes() + pts.tobytes()
    (tmp_path / "f.ply").write_bytes(head.encode() + body)
    np.testing.assert_array_equal(io.read_ply(tmp_path / "f.ply"), pts)
    for rgb in (None, np.zeros((0, 3), np.uint8)):
        path = io.write_ply(tmp_path / "e.ply", np.zeros((0, 3)), rgb=rgb, binary=False)
        assert io.read_ply(path).shape == (0, 3)
    (tmp_path / "t.ply").write_bytes(head.encode() + body[:-6])
    with pytest.raises(io.PlyError, match="t.ply: cannot read its data"):
        io.read_ply(tmp_path / "t.ply")


def _compressed_pcd(path: Path, pts: np.ndarray) -> int:
    import lzf

    soa = b"".join(pts[:, i].tobytes() for i in range(3))
    comp = lzf.compress(soa)
    head = (f"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {len(pts)}\nHEIGHT 1\n"
            f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(pts)}\nDATA binary_compressed\n")
    path.write_bytes(head.encode() + struct.pack("<II", len(comp), len(soa)) + comp)
    return len(soa)


def test_binary_compressed_pcd_reads_by_liblzf_and_as_the_fallback_does(rng, tmp_path, monkeypatch):
    """binary_compressed PCD of a depth-like cloud (an organised grid, NaN where no return, a
    smooth surface): read by python-neo-lzf's liblzf where it is installed (never the slow
    pure-Python decoder), and the same bytes as the pure-Python reader. (Its speed, ~1,100 MB/s
    once measured, is no unit test's business.)"""
    pytest.importorskip("lzf")
    h, w = 480, 640
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    z = 0.5 + 0.05 * np.sin(u / 40.0) + rng.normal(0, 1e-4, (h, w))
    pts = np.stack([(u - 320) * z / 600, (v - 240) * z / 600, z], -1).reshape(-1, 3).astype(np.float32)
    pts[rng.random(len(pts)) < 0.15] = np.nan
    _compressed_pcd(tmp_path / "d.pcd", pts)
    python_decoder = io.pcd.lzf_decompress_python

    def refuse(*args):
        raise AssertionError("the pure-Python LZF decoder ran although liblzf is installed")

    monkeypatch.setattr(io.pcd, "lzf_decompress_python", refuse)
    np.testing.assert_array_equal(io.read_pcd(tmp_path / "d.pcd"), pts)
    monkeypatch.setattr(io.pcd, "lzf_decompress_python", python_decoder)
    _compressed_pcd(tmp_path / "s.pcd", pts[:2000])  # the fallback, on a part (it is slow)
    raw = (tmp_path / "s.pcd").read_bytes()
    start = raw.index(b"binary_compressed\n") + len(b"binary_compressed\n")
    csize, usize = struct.unpack("<II", raw[start:start + 8])
    comp = raw[start + 8:start + 8 + csize]
    assert io.pcd.lzf_decompress_python(comp, usize) == io.pcd.lzf_decompress(comp, usize)
    for broken in (comp[:-3], b"\xff\xff" + comp):
        (tmp_path / "b.pcd").write_bytes(raw[:start] + struct.pack("<II", len(broken), usize) + broken)
        with pytest.raises(io.PcdError, match="b.pcd: corrupt binary_compressed data"):
            io.read_pcd(tmp_path / "b.pcd")


# ----------------------------------------------------------------------------- scenes and quiet

def test_an_object_path_with_quotes_builds_a_scene(tmp_path):
    """`--object` path containing `"` (and < & >): the MJCF escapes it; the object is seen."""
    from jaxzms.sim import meshes, render, scan_poses
    from jaxzms.sim import scene as scn

    folder = tmp_path / 'odd "dir" <&>'
    folder.mkdir()
    path = meshes.write_obj(folder / 'my "can" <1>.obj', meshes.OBJECTS["soda_can"]())
    scene = scn.single(path.stem, mesh_file=scn.user_object(path))
    model = scene.model()
    _, geom = render.depth_mujoco(model, scan_poses.THESIS_VIEWS[:1], jaxzms.Intrinsics.d435(424, 240),
                                  with_geom=True)
    assert (np.isin(geom, np.flatnonzero(model.geom_group == 2))).sum() > 500
    scene.save(folder / "saved.xml")
    import mujoco

    assert mujoco.MjModel.from_xml_path(str(folder / "saved.xml")).ngeom == model.ngeom


def test_user_meshes_leave_no_temporary_files_and_warp_is_quiet(tmp_path):
    """Every `--object` scan left a jaxzms_mesh_* folder; every scan printed "Failed to import
    warp": a fresh process prepares a mesh, asks for warp and mjx, and exits clean and quiet."""
    temp = tmp_path / "tmp"
    temp.mkdir()
    (temp / "jaxzms_mesh_999999999_stale").mkdir()  # what a killed process (no such pid) left
    code = textwrap.dedent("""
        from jaxzms.sim import meshes, render, scene
        mesh = meshes.write_obj(scene.Path(r"{m}"), meshes.OBJECTS["cube"]())
        path = scene.user_object(mesh)
        assert path.exists() and path.parent.name.startswith("jaxzms_mesh_"), path
        print("available:", render.warp_available())
        render.quiet_mjx()
    """).format(m=tmp_path / "cube.obj")
    out = subprocess.run([sys.executable, "-c", code], env={**ENV, "TMPDIR": str(temp)}, capture_output=True,
                         text=True, timeout=KILL_WAIT_S)
    assert out.returncode == 0, out.stderr
    assert "Failed to import" not in out.stdout + out.stderr
    assert out.stdout.strip() in ("available: False", "available: True")
    assert list(temp.iterdir()) == []
