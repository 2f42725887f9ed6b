"""Sweeps on a Ray cluster: the groups of `jaxzms.sweeps.zms_sweep` as Ray tasks, tolerant of lost workers.

The driver (the process that calls `run_sweep`) owns every file: it submits groups as tasks,
writes each group's rows to OUT/groups/<key>.csv (atomically, `jaxzms.sweeps.zms_sweep.write_group`) as
its task returns, and rebuilds results.csv as a one-process sweep does. Workers only compute
and return rows, so they need not see the driver's disk, and the files, the resumability and
the rows are those of `jaxzms.sweeps.zms_sweep.run_sweep`.

A task is one group: its cloud and the ZMS of every radius. A scene's groups form a *chain*,
run in the order a one-process sweep runs them (finest leaf first), each submitted when the one
before has returned, with the cloud capacity the ones before grew to: every group starts from
the capacity it starts from in a straight run, so its rows are the straight run's. Chains of
different scenes run side by side, at most one group per task slot, so a worker that returns a
group is the free one when the scene's next group is submitted and usually gets it: it reuses
the scene's depth images (kept per worker process, `VIEWS_KEPT`) and its compiled kernels.
Workers use the driver's persistent compilation cache, and the first group runs alone: the
others then load the kernels it compiled rather than all compiling the same ones at once.

Lost workers: a task whose worker dies (SIGKILL, out of memory, its node gone) is run again by
Ray (`max_retries`); an exception raised by the code is not retried: it stops the sweep, and
what finished stays on disk for a rerun. A retry recomputes only its one group: groups already
on disk are never submitted, a group that has returned is written once and never submitted
again, and a task's result (a few rows) travels back inline, so no lost object makes Ray
re-run a finished task.

`connected` (start or join a cluster), `task_options` and `run_chains` (ordered chains of
tasks with retries, results handed to the driver as they come) know nothing of sweeps: other
batch jobs can run on them.
"""

from __future__ import annotations

import contextlib
import os
import time
import warnings
from collections.abc import Callable, Hashable
from pathlib import Path

from jaxzms.common.compile import enable_compile_cache
from jaxzms.sweeps import store, zms_sweep

MAX_RETRIES = 3
"""Times Ray reruns a task whose worker died, before the sweep gives up (groups done are kept)."""

VIEWS_KEPT = 2
"""Scenes whose depth images a worker process keeps for the scene's next groups."""

ENV_PASSED = ("JAX_PLATFORMS", "XLA_FLAGS", "JAXZMS_WALK", "XLA_PYTHON_CLIENT_PREALLOCATE",
              "XLA_PYTHON_CLIENT_MEM_FRACTION")
"""Environment variables of the driver that its workers get too (those that are set)."""


def parse_address(spec: str) -> tuple[str | None, int]:
    """`--ray` as (address to join, or None to start a local cluster; its workers, or 0)."""
    spec = spec.strip()
    if spec == "local":
        return None, os.cpu_count() or 1
    if spec.startswith("local:"):
        count = spec.removeprefix("local:")
        if not count.isdigit() or int(count) < 1:
            raise ValueError(f"--ray {spec}: expected local:N with N >= 1 workers")
        return None, int(count)
    if not spec:
        raise ValueError("--ray: expected local, local:N or a cluster address (host:port, auto)")
    return spec, 0


def import_ray():
    """The `ray` module, or a ValueError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ValueError("--ray needs Ray: pip install -e '.[ray]' (or pip install 'ray>=2.40')") from None
    return ray


def runtime_env(ship_source: bool) -> dict:
    """Workers' runtime environment: the driver's JAX settings (`ENV_PASSED`) and, if
    `ship_source`, the driver's jaxzms source (Ray's py_modules), so that workers on other hosts
    run the driver's code whatever jaxzms they have installed (they need its dependencies)."""
    env: dict = {"env_vars": {k: os.environ[k] for k in ENV_PASSED if k in os.environ}}
    if ship_source:
        env["py_modules"] = [str(Path(__file__).resolve().parent)]
    return env


@contextlib.contextmanager
def connected(spec: str, *, ship_source: bool | None = None):
    """Start a local Ray cluster (`local`, `local:N`: N worker CPUs, all local GPUs) or join a
    running one (its address: host:port, or `auto`); yields the `ray` module and shuts the
    connection (and a local cluster) down on exit. Workers' output goes to Ray's log files
    (/tmp/ray/session_latest/logs), not the driver's terminal.

    Args:
      ship_source: send the driver's jaxzms to the workers (default: when joining a cluster;
        a local cluster's workers import the driver's own jaxzms).
    """
    import logging

    ray = import_ray()
    address, workers = parse_address(spec)
    ship = address is not None if ship_source is None else ship_source
    kwargs = dict(runtime_env=runtime_env(ship), log_to_driver=False, logging_level=logging.WARNING)
    with warnings.catch_warnings():
        # Ray starts its processes by fork + exec, which JAX's fork warning does not tell apart.
        warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning)
        if address is None:
            ray.init(num_cpus=workers, include_dashboard=False, **kwargs)
        else:
            ray.init(address=address, **kwargs)
    try:
        yield ray
    finally:
        ray.shutdown()


def driver_on_cpu() -> None:
    """Keep this process's JAX on the CPU (if no JAX backend has started yet): a sweep's driver
    computes nothing, and on a GPU host JAX would otherwise take most of each GPU's memory
    that the workers of a local cluster need."""
    import jax

    jax.config.update("jax_platforms", "cpu")


def task_options(ray) -> dict:
    """Resources of one task: a GPU where the cluster has GPUs, else a CPU. (Ray starts a
    fresh worker process for each GPU task, its default, so a GPU is never held by an idle
    process; a CPU worker process runs task after task.)"""
    return {"num_gpus": 1} if ray.cluster_resources().get("GPU", 0) >= 1 else {"num_cpus": 1}


def task_slots(ray, options: dict) -> int:
    """Tasks of `options` the cluster runs at once (at least 1: more are queued by Ray)."""
    have = ray.cluster_resources()
    need = {"GPU": options.get("num_gpus", 0), "CPU": options.get("num_cpus", 1)}
    return max(1, min(int(have.get(k, 0) // v) for k, v in need.items() if v))


def _result(ray, ref, what: str, retries: int):
    """ray.get, with the task's own exception raised as itself (not wrapped), and a worker lost
    more often than `retries` allows as a ConnectionError."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as err:
        cause = getattr(err, "cause", None)
        raise (cause if isinstance(cause, Exception) else err) from None
    except ray.exceptions.RayError as err:
        raise ConnectionError(f"lost the Ray worker running {what} {retries + 1} times: {err}") from None


def run_chains(ray, remote, chains: dict[Hashable, list], args: Callable[[Hashable, object], tuple],
               done: Callable[[Hashable, object, object], None], *, options: dict, retries: int = MAX_RETRIES,
               label: Callable[[object], str] = str, warm_up: bool = False) -> None:
    """Run `remote` (a `ray.remote` function) over ordered chains of items: a chain's items one
    after another, each submitted once the one before has returned and `done` has handled it;
    chains side by side, at most `task_slots` tasks at once. Tasks whose worker dies are rerun
    by Ray up to `retries` times; an exception raised in a task is raised here, and the tasks
    still running are cancelled.

    Args:
      chains: key -> items, in order (start chains in this dict's order).
      args: (key, item) -> the task's arguments, read when it is submitted (after the chain's
        earlier items are done: carry state through them).
      done: (key, item, result), called on the driver as each task returns, in return order.
      warm_up: run the first task alone, the others once it has returned: where workers share
        a persistent compilation cache, they load the kernels it compiled instead of all
        compiling the same ones at once.
    """
    left = {key: list(items) for key, items in chains.items() if items}
    waiting = list(left)
    running: dict = {}  # ObjectRef -> (key, item)
    task = remote.options(**options, max_retries=retries, retry_exceptions=False)

    def submit(key):
        item = left[key].pop(0)
        running[task.remote(*args(key, item))] = (key, item)

    try:
        while waiting or running:
            free = (1 if warm_up else task_slots(ray, options)) - len(running)
            while waiting and (free > 0 or not running):
                submit(waiting.pop(0))
                free -= 1
            (ref,), _ = ray.wait(list(running), num_returns=1)
            key, item = running.pop(ref)
            done(key, item, _result(ray, ref, label(item), retries))
            del ref  # nothing keeps a finished task's result: Ray never rebuilds it
            warm_up = False
            if left[key]:
                submit(key)
    finally:
        for ref in running:
            with contextlib.suppress(Exception):
                ray.cancel(ref)


_VIEWS: dict = {}


def compute_group(group: zms_sweep.Group, radii, resolution, trajectory: str, max_points: int,
                  cache: tuple[str, float] | None = None) -> list[dict]:
    """A task: one group's rows (`jaxzms.sweeps.zms_sweep.run_group`), on a worker. The scene is rendered
    unless this process rendered it for an earlier group (the rows' `render_s` is then that
    render's seconds again, as the rows of a scene's groups repeat it in a straight sweep).

    Args:
      cache: the driver's persistent compilation cache (folder, min compile seconds), used too
        unless this process has its own: a restarted worker loads what others compiled.
    """
    if cache is not None:  # the one path that turns the cache on; a folder this process set wins
        enable_compile_cache(cache[0], min_compile_time_s=cache[1])
    scene = (group.scene, group.seed)
    key = (scene, tuple(resolution), trajectory)
    if key not in _VIEWS:
        while len(_VIEWS) >= VIEWS_KEPT:
            _VIEWS.pop(next(iter(_VIEWS)))
        _VIEWS[key] = zms_sweep.render_scenes([scene], resolution, trajectory)[scene]
    return zms_sweep.run_group(group, radii, resolution, trajectory, _VIEWS[key], max_points)


def _compile_cache() -> tuple[str, float] | None:
    import jax

    folder = jax.config.jax_compilation_cache_dir
    return (folder, float(jax.config.jax_persistent_cache_min_compile_time_secs)) if folder else None


HEAVY_SCENES = ("clutter", "clutter_drop", "clutter_grid")
"""Scenes whose chains start first: a 15-object clutter cloud is ~10x a single object's, so
its chain, started late, would be the sweep's tail."""


def chain_order(pending: list[zms_sweep.Group], warm_up: bool = False) -> dict:
    """The pending groups as chains, {(scene, seed): its groups in order}, in the order they
    start: the heavy scenes' first; with `warm_up`, a light scene's chain before them (its
    first group runs alone, and compiles the kernels the other light scenes use)."""
    chains: dict = {}
    for g in pending:
        chains.setdefault((g.scene, g.seed), []).append(g)
    heavy = [k for k in chains if k[0] in HEAVY_SCENES]
    light = [k for k in chains if k[0] not in HEAVY_SCENES]
    order = light[:1] + heavy + light[1:] if warm_up else heavy + light
    return {k: chains[k] for k in order}


def _scene_chains(ray, gdir: Path, pending: list[zms_sweep.Group], radii, resolution, trajectory: str,
                  shared: bool | None, bar, task, retries: int) -> dict:
    """Run the pending groups as chains per scene, writing each as it returns; the seconds."""
    options = task_options(ray)
    shared = "num_gpus" in options if shared is None else shared
    first = zms_sweep.shared_cloud_capacity(resolution, trajectory) if shared else zms_sweep.FIRST_CAPACITY
    cache, timing = _compile_cache(), {"write_s": 0.0}
    chains = chain_order(pending, warm_up=cache is not None)
    capacity: dict = {}  # scene -> the largest cloud capacity its groups took so far
    bar.update(task, description=f"Ray: {task_slots(ray, options)} task slots")

    def args(scene, g):
        return g, radii, resolution, trajectory, first if shared else capacity.get(scene, first), cache

    def done(scene, g, rows):
        t0 = time.perf_counter()
        capacity[scene] = max(capacity.get(scene, 0), int(rows[0]["max_points"]))
        zms_sweep.write_group(gdir, g, rows)
        timing["write_s"] += time.perf_counter() - t0
        bar.update(task, description=zms_sweep.group_label(g), advance=1)

    t0 = time.perf_counter()
    run_chains(ray, ray.remote(compute_group), chains, args, done, options=options, retries=retries,
               label=lambda g: f"group {g.key}", warm_up=cache is not None)
    return {"groups_s": time.perf_counter() - t0 - timing["write_s"], **timing}


def run_sweep(out: Path, todo: list[zms_sweep.Group], radii, *, ray: str = "local", resolution=(640, 480),
              trajectory: str = "thesis", progress: bool = True, metadata: dict | None = None,
              shared_capacity: bool | None = None, max_retries: int = MAX_RETRIES) -> dict:
    """`jaxzms.sweeps.zms_sweep.run_sweep` with the groups as Ray tasks (one GPU each where the cluster has
    GPUs, else one CPU): the same files, resumability and rows. The driver connects to Ray only
    if a group is missing.

    Args:
      ray: `local` (a local cluster of one worker per core), `local:N` (N workers) or the
        address of a running cluster (host:port, or `auto` for the one on this host).
      shared_capacity: as `jaxzms.sweeps.zms_sweep.run_sweep`'s; default: shared where tasks get GPUs.
      max_retries: reruns of a task whose worker died.

    Returns {"computed", "skipped", "rows"} and, if anything was computed, "cluster_s" (starting
    or joining the cluster), "groups_s" (from the first task to the last result, writing apart)
    and "write_s".
    """
    out = Path(out)
    meta = {**(metadata or {}), "ray": {"cluster": ray, "max_retries": max_retries}}
    gdir = zms_sweep.prepare_sweep(out, todo, radii, resolution, trajectory, meta)
    pending = zms_sweep.pending_groups(gdir, todo)
    parse_address(ray)  # a bad --ray fails before a cluster starts
    timing: dict = {}
    with store.progress_bar(progress) as bar:
        task = bar.add_task("starting Ray", total=len(todo), completed=len(todo) - len(pending))
        if pending:
            t0 = time.perf_counter()
            with connected(ray) as rt:
                timing["cluster_s"] = time.perf_counter() - t0
                meta["ray"]["resources"] = {k: float(v) for k, v in rt.cluster_resources().items()
                                            if k in ("CPU", "GPU")}
                zms_sweep.prepare_sweep(out, todo, radii, resolution, trajectory, meta)
                timing |= _scene_chains(rt, gdir, pending, radii, resolution, trajectory, shared_capacity,
                                        bar, task, max_retries)
    rows = zms_sweep.write_results(out, todo)
    return {"computed": len(pending), "skipped": len(todo) - len(pending), "rows": rows, **timing}


__all__ = [
    "ENV_PASSED", "HEAVY_SCENES", "MAX_RETRIES", "VIEWS_KEPT", "chain_order", "compute_group",
    "connected", "driver_on_cpu", "import_ray", "parse_address", "run_chains", "run_sweep",
    "runtime_env", "task_options", "task_slots"
]
