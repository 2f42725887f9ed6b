"""jaxzms sweep --ray: a local 2-worker cluster that loses a worker mid-sweep gives a straight
run's rows, and writes every group file once. Skipped without Ray (pip install -e ".[ray]")."""

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("ray")

from jaxzms.sweeps import ray_cluster  # noqa: E402

ARGS = ["--scenes", "cube", "soda_can", "two_cubes", "--voxel-sizes", "0.003", "0.005", "--radii", "0.006",
        "0.012", "--resolution", "424x240"]
GROUPS = 3 * 2
TIMING = {"render_s", "cloud_s", "cloud_compile_s", "zms_s", "zms_compile_s"}
TASK_TITLE = "ray::compute_group"
"""A Ray worker's process title while it runs a sweep group (`ray::IDLE` between tasks)."""


def _sweep(out, env, *extra, wait=True):
    cmd = [sys.executable, "-m", "jaxzms.cli", "sweep", *ARGS, "--out", str(out), *extra]
    if wait:
        return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)


def _rows(path):
    with open(path, newline="") as f:
        return [{k: v for k, v in row.items() if k not in TIMING} for row in csv.DictReader(f)]


def _descends_from(pid: int, ancestor: int) -> bool:
    for _ in range(8):
        try:
            pid = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            return False
        if pid == ancestor:
            return True
        if pid <= 1:
            return False
    return False


def _busy_workers(driver: int) -> list[int]:
    """PIDs of the driver's Ray workers that are running a group now."""
    busy = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                title = (entry / "cmdline").read_bytes().split(b"\0")[0].decode(errors="replace")
            except OSError:
                continue
            if title.startswith(TASK_TITLE) and _descends_from(int(entry.name), driver):
                busy.append(int(entry.name))
    return busy


def _files(groups: Path) -> dict[str, tuple[int, int]]:
    out = {}
    for path in groups.glob("*.csv"):
        try:
            st = path.stat()
        except FileNotFoundError:
            continue
        out[path.name] = (st.st_ino, st.st_mtime_ns)
    return out


def test_parse_address():
    assert ray_cluster.parse_address("local:3") == (None, 3)
    assert ray_cluster.parse_address("local") == (None, os.cpu_count() or 1)
    assert ray_cluster.parse_address("10.0.0.1:6379") == ("10.0.0.1:6379", 0)
    for bad in ("local:0", "local:x", ""):
        with pytest.raises(ValueError):
            ray_cluster.parse_address(bad)


def test_run_chains_keeps_each_chain_in_order_and_raises_a_task_error():
    """Chains run item after item with state carried from the results before; an exception
    raised in a task comes out of `run_chains` as itself."""
    def work(item, carried):
        if item == "boom":
            raise ValueError("boom in a task")
        return carried + item

    with ray_cluster.connected("local:2") as ray:
        options = ray_cluster.task_options(ray)
        assert options == {"num_cpus": 1} and ray_cluster.task_slots(ray, options) == 2
        total, order = {}, []

        def done(key, item, result):
            total[key] = result
            order.append((key, item))

        remote = ray.remote(work)
        chains = {"a": [1, 2, 3], "b": [10, 20]}
        ray_cluster.run_chains(ray, remote, chains, lambda key, item: (item, total.get(key, 0)), done,
                               options=options, warm_up=True)
        assert total == {"a": 6, "b": 30}
        assert [i for k, i in order if k == "a"] == [1, 2, 3]
        assert [i for k, i in order if k == "b"] == [10, 20]
        with pytest.raises(ValueError, match="boom in a task"):
            ray_cluster.run_chains(ray, remote, {"c": [1, "boom", 2]}, lambda key, item: (item, 0), done,
                                   options=options)
        assert ("c", 2) not in order


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/cmdline").exists(), reason="finds Ray's workers through /proc")
def test_ray_sweep_loses_a_worker_and_equals_a_straight_run(tmp_path):
    """`--ray local:2`; once a group is on disk, SIGKILL a worker that is running one. Ray reruns
    that task; the sweep finishes with a straight run's rows, and no group file is written twice
    (each keeps the inode and mtime it first had). The Ray run compiles into a fresh cache, so
    its first groups take seconds: time to find a busy worker; the straight run after it loads
    the kernels from that cache."""
    env = dict(os.environ, JAX_PLATFORMS="cpu", JAXZMS_COMPILE_CACHE=str(tmp_path / "xla"))
    out = tmp_path / "ray"
    proc = _sweep(out, env, "--ray", "local:2", wait=False)
    seen: dict[str, tuple[int, int]] = {}
    killed, before = None, {}
    deadline = time.time() + 240
    while proc.poll() is None and time.time() < deadline:
        now = _files(out / "groups")
        for name, stamp in now.items():
            seen.setdefault(name, stamp)
            assert now[name] == seen[name], f"{name} was written again"
        if killed is None and now:
            busy = _busy_workers(proc.pid)
            if busy:
                killed, before = busy[0], dict(now)
                os.kill(killed, signal.SIGKILL)
        time.sleep(0.02)
    log = proc.communicate(timeout=60)[0]
    assert proc.returncode == 0, log
    assert killed is not None, "no worker was caught running a group (the sweep ran too fast)\n" + log
    assert 1 <= len(before) < GROUPS
    assert f"{GROUPS} groups computed, 0 already done" in log, log
    after = _files(out / "groups")
    assert set(after) == set(seen) and len(after) == GROUPS
    assert all(after[name] == stamp for name, stamp in seen.items()), "a group file was rewritten"
    assert not list((out / "groups").glob(".*.tmp"))

    ref = tmp_path / "straight"
    res = _sweep(ref, env)
    assert res.returncode == 0, res.stderr
    assert _rows(out / "results.csv") == _rows(ref / "results.csv")
    assert len(_rows(ref / "results.csv")) == GROUPS * 2

    # A rerun finds everything on disk: no cluster starts and nothing is rewritten.
    res = _sweep(out, env, "--ray", "local:2")
    assert res.returncode == 0 and f"0 groups computed, {GROUPS} already done" in res.stderr, res.stderr
    assert _files(out / "groups") == after
