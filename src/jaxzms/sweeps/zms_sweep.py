"""Batch sweeps: scenes x voxel sizes x radii (x near cut-off, noise), resumable, tidy CSV.

A *group* is one (scene, voxel size, near cut-off, noise) combination: its cloud is built once
(one batched pipeline call) and the ZMS of every radius comes from one call vmapped over the
radii. Each finished group is written atomically to `groups/<key>.csv`; a rerun skips groups
whose file exists, so a run killed at any moment (SIGKILL included) loses nothing it finished
and computes nothing twice. `results.csv` is rebuilt from the group files at the end.

Scenes are rendered once for all their groups (`RENDER_AHEAD` at a time, on one thread per
core); a row's `render_s` is its scene's share of that batch's wall time, so it repeats in
every group of the scene. The groups of a scene run finest leaf first and share its cloud
capacity (on accelerators one capacity serves the whole sweep: `run_sweep`'s
`shared_capacity`), and the ZMS runs on the device-resident cloud padded to it, with the
padded size as its capacity, so that a sweep compiles a few kernels rather than one per group
(a default sweep on CPU: 29 -> 6).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxzms.cloud import pipeline
from jaxzms.cloud.capacity import Capacities, RunOutcome, run_growing
from jaxzms.common.compile import compiled_once, next_pow2
from jaxzms.kernels.checks import positive
from jaxzms.kernels.overflow import reduce_flags
from jaxzms.kernels.zms import zero_moment_shift
from jaxzms.sweeps import store
from jaxzms.sweeps.store import hashed_key, is_done, progress_bar, write_metadata

COLUMNS = (
    "scene", "voxel_size_m", "radius_m", "near_m", "noise_px", "seed", "points", "ball_mean", "ball_max",
    "zms_norm_mean_m", "zms_norm_p50_m", "zms_norm_p95_m", "zms_norm_max_m", "render_s", "cloud_s",
    "cloud_compile_s", "zms_s", "zms_compile_s", "max_points", "cell_capacity", "group",
)

MIN_CELL_CAPACITY = 256
"""Smallest ZMS capacity of the cloud pipeline's own ZMS in a sweep (at the smallest radius).
The walks' work tracks the points actually in each cell, not the capacity, so one floor lets
groups of different leaves share one compiled pipeline (a compile costs ~1 s)."""


@dataclasses.dataclass(frozen=True)
class Group:
    scene: str
    voxel_size: float
    near: float
    noise_px: float
    seed: int

    @property
    def key(self) -> str:
        return hashed_key(f"{self.scene}_v{self.voxel_size * 1e3:g}mm_n{self.near:g}_s{self.noise_px:g}",
                          self.scene, f"{self.voxel_size:.9g}", f"{self.near:.9g}", f"{self.noise_px:.9g}",
                          str(self.seed))


def groups(scenes, voxel_sizes, nears=(0.2,), noises=(0.0,), seed: int = 0, *,
           layout: str = "drop") -> list[Group]:
    """All groups, in a fixed order (scene slowest); 'clutter' becomes 'clutter_<layout>'."""
    from jaxzms.sim.scene_registry import scene_label

    return [
        Group(scene_label(s, layout), float(v), float(n), float(z), seed)
        for s, n, z, v in itertools.product(scenes, nears, noises, voxel_sizes)
    ]


def _percentile(ordered, n, q):
    """NumPy's default (linear) percentile q of the first n values of an ascending array."""
    pos = q * jnp.maximum(n - 1, 0).astype(jnp.float32)
    lo = jnp.floor(pos).astype(jnp.int32)
    hi = jnp.minimum(lo + 1, jnp.maximum(n - 1, 0))
    return ordered[lo] + (ordered[hi] - ordered[lo]) * (pos - lo)


def _statistics(shift, count, flags, valid):
    """The sweep's per-radius numbers, on the device: only scalars come back to the host."""
    n = jnp.sum(valid, dtype=jnp.int32)
    safe_n = jnp.maximum(n, 1).astype(jnp.float32)
    norm = jnp.linalg.norm(shift, axis=1)
    ordered = jnp.sort(jnp.where(valid, norm, jnp.inf))
    cnt = jnp.where(valid, count, 0)
    none = n == 0
    return {
        "ball_mean": jnp.sum(cnt).astype(jnp.float32) / safe_n,
        "ball_max": jnp.max(cnt),
        "zms_norm_mean_m": jnp.sum(jnp.where(valid, norm, 0.0)) / safe_n,
        "zms_norm_p50_m": jnp.where(none, 0.0, _percentile(ordered, n, 0.5)),
        "zms_norm_p95_m": jnp.where(none, 0.0, _percentile(ordered, n, 0.95)),
        "zms_norm_max_m": jnp.max(jnp.where(valid, norm, 0.0)),
        "flags": reduce_flags(jnp.where(valid, flags, 0)),
    }


@functools.cache
def _zms_over_radii(cell_capacity: int, sharded: bool):
    """One jitted call for all radii, returning `_statistics` per radius.

    On one device the radii run one after another (lax.map): each walks its own cells only, where
    a vmap would make every radius walk as long as the largest. Sharded over several devices,
    each device vmaps its share of the radii.
    """

    def one(points, valid, r):
        z = zero_moment_shift(points, r, valid=valid, cell_capacity=cell_capacity)
        return _statistics(z.shift, z.count, z.flags, valid)

    def run(points, valid, radii):
        if sharded:
            return jax.vmap(lambda r: one(points, valid, r))(radii)
        return jax.lax.map(lambda r: one(points, valid, r), radii)

    return jax.jit(run)


def _radii_sharding(radii: np.ndarray):
    """Shard the radius axis over all local devices when there are several and it divides."""
    devices = jax.local_devices()
    if len(devices) > 1 and len(radii) % len(devices) == 0:
        from jax.sharding import Mesh, NamedSharding, PartitionSpec

        return NamedSharding(Mesh(np.array(devices), ("r",)), PartitionSpec("r"))
    return None


_COMPILED: dict = {}


def _zms_compiled(cell_capacity: int, size: int, radii, sharded: bool):
    """(compiled `_zms_over_radii` for a (size, 3) cloud, compile seconds: 0 if it was cached)."""
    cloud = (jax.ShapeDtypeStruct((size, 3), jnp.float32), jax.ShapeDtypeStruct((size,), jnp.bool_))
    return compiled_once(
        _COMPILED,
        (cell_capacity, sharded, size, radii.shape),
        _zms_over_radii(cell_capacity, sharded),
        *cloud,
        radii,
    )


def zms_rows(
    points, radii, *, cell_capacity: int | None = None, size: int | None = None, count: int | None = None
) -> tuple[list[dict], float, float, int]:
    """ZMS statistics of one cloud at every radius, in one call over the radii.

    The capacity is, by default, the padded size itself: no cell can hold more, so every cell
    is scanned whole and one run is exact. The walks' work tracks the points actually in each
    cell, not the capacity, so this costs nothing and spares a pre-pass per radius; and clouds
    padded to one size share one compiled kernel whatever their cells. If `cell_capacity` is
    given, that capacity is grown until no cell is cut (`jaxzms.cloud.capacity.run_growing`). The
    statistics are computed on the device; only they come back.

    Args:
      points: (n, 3) the cloud; or, with `count`, a padded (P, 3) cloud (NumPy or on the
        device) whose first `count` rows are the points.
      size: rows the cloud is padded to (>= n; default the next power of two; ignored with
        `count`).

    Returns (rows, run seconds, compile seconds, cell_capacity used).
    """
    labels = [float(r) for r in radii]  # as given, not float32-rounded
    radii = np.asarray(radii, np.float32)
    if count is None:
        n = len(points)
        size = next_pow2(max(n, 16)) if size is None else size
        if size < n:
            raise ValueError(f"size {size} < {n} points")
        pts = np.zeros((size, 3), np.float32)
        pts[:n] = points
    else:
        n, pts = int(count), points
        size = pts.shape[0]
    valid = jnp.arange(size) < n
    sharding = _radii_sharding(radii)
    r_dev = jax.device_put(radii, sharding) if sharding is not None else jnp.asarray(radii)

    def attempt(caps: Capacities) -> RunOutcome:
        fn, compile_s = _zms_compiled(caps.cell_capacity, size, r_dev, sharding is not None)
        t0 = time.perf_counter()
        res = jax.device_get(jax.block_until_ready(fn(pts, valid, r_dev)))
        flags = int(np.bitwise_or.reduce(res["flags"]))
        return RunOutcome(res, flags, {}, compile_s, time.perf_counter() - t0)

    # By default the capacity is the padded size: no cell can hold more, so one run is exact.
    res, info = run_growing(
        attempt,
        Capacities(cell_capacity=cell_capacity or size),
        limits={"cell_capacity": size},
        what="sweep ZMS",
    )
    rows = []
    for k, r in enumerate(labels):
        row = {"radius_m": r, "points": n}
        row.update({key: float(v[k]) for key, v in res.items() if key != "flags"})
        row["ball_max"] = int(res["ball_max"][k])
        rows.append(row)
    return rows, info.run_s, info.compile_s, info.capacities.cell_capacity


def _config(group: Group, resolution) -> pipeline.CloudConfig:
    from jaxzms.kernels.camera import Intrinsics

    return pipeline.CloudConfig(
        intrinsics=Intrinsics.d435(*resolution), depth_min=group.near, noise_px=group.noise_px,
        fusion="none",  # a sweep measures the thesis's construction under each noise level
    )


def render_scenes(keys: list[tuple[str, int]], resolution=(640, 480), trajectory: str = "thesis"):
    """{(scene, seed): (depth (V, H, W), poses (V, 4, 4), render seconds)} for each key, rendered
    all together (C MuJoCo on one thread per core). Depth is geometry only: near cut-off and
    noise are applied by the cloud pipeline, so all groups of a scene share it. The seconds are
    each scene's share of the whole call, building the scenes (meshes, MjModels) included."""
    from jaxzms.kernels.camera import Intrinsics
    from jaxzms.sim import scan as sim_scan
    from jaxzms.sim import scene_registry

    if not keys:
        return {}
    t0 = time.perf_counter()
    config = pipeline.CloudConfig(intrinsics=Intrinsics.d435(*resolution))
    scenes = [scene_registry.named_scene(name, seed=seed) for name, seed in keys]
    views = sim_scan.render_views(scenes, config, trajectory)
    share = (time.perf_counter() - t0) / len(keys)
    return {k: (views.depth[i], views.poses[i], share) for i, k in enumerate(keys)}


def _pipeline_cell_capacity(group: Group, radii) -> int:
    return max(MIN_CELL_CAPACITY, pipeline.default_cell_capacity(group.voxel_size, float(np.min(radii))))


def _views_per_scan(trajectory: str) -> int:
    from jaxzms.sim import scan_poses as traj

    return len(traj.THESIS_VIEWS) if trajectory == "thesis" else traj.LOOK_AT_VIEWS


def _compile_ahead(pending: list[Group], radii, resolution, trajectory: str, capacity: int):
    """Compile, on a background thread, the pipeline and ZMS that `run_group` will call with a
    shared `capacity`, so that compiling overlaps rendering. Returns the thread's future."""
    from concurrent.futures import ThreadPoolExecutor

    views = _views_per_scan(trajectory)
    todo = dict.fromkeys((_config(g, resolution), _pipeline_cell_capacity(g, radii)) for g in pending)
    radii = np.asarray(radii, np.float32)

    def work():
        t0 = time.perf_counter()
        for config, cell_capacity in todo:
            pipeline.compile_scan_clouds(config, capacity, cell_capacity, 1, views)
        if _radii_sharding(radii) is None:
            _zms_compiled(capacity, capacity, jnp.asarray(radii), False)
        return time.perf_counter() - t0

    pool = ThreadPoolExecutor(1)
    future = pool.submit(work)
    pool.shutdown(wait=False)
    return future


def run_group(
    group: Group,
    radii,
    resolution=(640, 480),
    trajectory: str = "thesis",
    views=None,
    max_points: int = 1 << 15,
) -> list[dict]:
    """Scan one group's scene at its settings, then ZMS at every radius.

    Args:
      views: optional (depth, poses, render seconds) of the group's scene (`render_scenes`);
        rendered here if not given.
      max_points: first cloud capacity (grown on overflow; the rows' `max_points` says what it
        took). The cloud is ZMS'd padded to it, so groups of one capacity share both kernels.
    """
    config = _config(group, resolution)
    if views is None:
        key = (group.scene, group.seed)
        views = render_scenes([key], resolution, trajectory)[key]
    depth, poses, render_s = views
    # The pipeline's own ZMS runs at the smallest radius (cheap); the sweep's come after. Its
    # capacity is floored at MIN_CELL_CAPACITY, so that leaves do not split compiled pipelines.
    r_min = float(np.min(radii))
    out, info = pipeline.run_scan_clouds(
        depth[None],
        poses[None],
        group.voxel_size,
        r_min,
        config,
        seed=group.seed,
        max_points=max_points,
        cell_capacity=_pipeline_cell_capacity(group, radii),
        to_host=False,
    )
    # The cloud stays on the device, padded to its capacity (valid rows first).
    rows, zms_s, zms_compile_s, cap = zms_rows(out.points[0], radii, count=int(out.count[0]))
    base = {
        "scene": group.scene,
        "voxel_size_m": group.voxel_size,
        "near_m": group.near,
        "noise_px": group.noise_px,
        "seed": group.seed,
        "render_s": render_s,
        "cloud_s": info.run_s,
        "cloud_compile_s": info.compile_s,
        "zms_s": zms_s,
        "zms_compile_s": zms_compile_s,
        "max_points": info.capacities.max_points,
        "cell_capacity": cap,
        "group": group.key,
    }
    return [{**base, **r} for r in rows]


def _in_scan_order(pending: list[Group]) -> list[Group]:
    """Groups of one scene together (scenes in first-seen order), finest leaf first: the finest
    leaf needs the largest capacity, which the scene's coarser leaves then reuse instead of
    compiling kernels of their own. (Results are written in the order asked for.)"""
    first = {}
    for g in pending:
        first.setdefault((g.scene, g.seed), len(first))
    return sorted(pending, key=lambda g: (first[(g.scene, g.seed)], g.near, g.noise_px, g.voxel_size))


RENDER_AHEAD = 16
"""Scenes rendered together (and held in memory) when a sweep needs a new one."""

FIRST_CAPACITY = 1 << 15
"""First cloud capacity of a scene's first group, when capacities are per scene (grown on
overflow; the scene's later groups start from the largest it took)."""


def check_sweep(todo: list[Group], radii, resolution) -> None:
    """Refuse unknown scenes and bad values before anything is written or compiled."""
    from jaxzms.sim.scene_registry import scene_names

    unknown = sorted({g.scene for g in todo} - set(scene_names()))
    if unknown:
        raise ValueError(f"unknown scene(s) {unknown}; choose from {scene_names()}")
    positive("radii", radii)
    positive("voxel sizes", [g.voxel_size for g in todo])
    for g in todo:
        _config(g, resolution)  # CloudConfig checks the near cut-off and noise


def prepare_sweep(out: Path, todo: list[Group], radii, resolution, trajectory: str,
                  metadata: dict | None) -> Path:
    """Check everything a sweep will use (`check_sweep`), then write metadata.json; returns the
    groups folder."""
    from jaxzms.cloud.outputs import environment

    check_sweep(todo, radii, resolution)
    gdir = store.groups_folder(out)
    write_metadata(out, todo, {"radii_m": [float(r) for r in radii], "resolution": list(resolution),
                               "trajectory": trajectory, "environment": environment(), **(metadata or {})})
    return gdir


def pending_groups(gdir: Path, todo: list[Group]) -> list[Group]:
    """The groups whose file is not in `gdir` yet, in the order a sweep computes them (a scene's
    groups together, finest leaf first)."""
    return _in_scan_order([g for g in todo if not is_done(gdir, g)])


def write_group(gdir: Path, group: Group, rows: list[dict]) -> None:
    """Write a finished group's rows to `gdir/<key>.csv`, atomically: a rerun skips it."""
    store.write_group(gdir, group, rows, COLUMNS)


def write_results(out: Path, todo: list[Group]) -> int:
    """Rebuild OUT/results.csv from the group files, in the order asked for; returns its rows."""
    return store.write_results(out, todo, COLUMNS)


def shared_cloud_capacity(resolution, trajectory: str) -> int:
    """The one cloud capacity of a sweep with a shared capacity: no cloud has more points than
    its views have pixels."""
    return next_pow2(_views_per_scan(trajectory) * resolution[0] * resolution[1])


def group_label(group: Group) -> str:
    """A group as the progress bar names it."""
    return f"{group.scene} voxel {group.voxel_size * 1e3:g} mm"


def run_sweep(out: Path, todo: list[Group], radii, *, resolution=(640, 480), trajectory="thesis",
              progress: bool = True, metadata: dict | None = None,
              shared_capacity: bool | None = None) -> dict:
    """Run every group not yet done; rebuild results.csv.

    Returns {"computed", "skipped", "rows"}, where the seconds went if anything was computed:
    "render_s" (scenes built and rendered), "groups_s" (the groups' pipelines and ZMS, host
    work between them included), "write_s" (group files, atomically, fsynced), and with a
    shared capacity "compile_ahead_s" (the background compile: the rows' compile times exclude
    it) and "compile_wait_s" (how long the sweep waited for it after the first render).
    (`jaxzms.sweeps.ray_cluster.run_sweep` runs the same groups as Ray tasks, with the same files.)

    Args:
      shared_capacity: one cloud capacity for all groups, the views' pixel count (an upper
        bound on any cloud of them: padding, but one compiled pipeline and ZMS for the whole
        sweep, compiled on a background thread while the first scenes render), instead of one
        per scene grown to fit (tight: cheaper where padding costs). Default: shared on
        accelerators, where padding is nearly free and a compile costs seconds; per scene on
        CPU.
    """
    out = Path(out)
    gdir = prepare_sweep(out, todo, radii, resolution, trajectory, metadata)
    pending = pending_groups(gdir, todo)
    shared = jax.default_backend() != "cpu" if shared_capacity is None else shared_capacity
    capacity: dict = {}  # (scene, seed), or None if shared -> the largest cloud capacity so far
    ahead, timing = None, {}
    if shared and pending:
        # One capacity for every group, known before anything renders, so its kernels compile
        # while the scenes render.
        capacity[None] = shared_cloud_capacity(resolution, trajectory)
        ahead = _compile_ahead(pending, radii, resolution, trajectory, capacity[None])
    done = 0
    with progress_bar(progress) as bar:
        task = bar.add_task("sweep groups", total=len(todo), completed=len(todo) - len(pending))
        rendered: dict = {}
        for i, g in enumerate(pending):
            if (g.scene, g.seed) not in rendered:
                # The scenes of the next groups, rendered together (one thread per core).
                bar.update(task, description="rendering")
                keys = list(dict.fromkeys((h.scene, h.seed) for h in pending[i:]))[:RENDER_AHEAD]
                t0 = time.perf_counter()
                rendered = render_scenes(keys, resolution, trajectory)
                timing["render_s"] = timing.get("render_s", 0.0) + time.perf_counter() - t0
                if ahead is not None:
                    t0 = time.perf_counter()
                    timing["compile_ahead_s"] = ahead.result()  # or its error, raised here
                    timing["compile_wait_s"] = time.perf_counter() - t0
                    ahead = None
            bar.update(task, description=group_label(g))
            key = (g.scene, g.seed)
            slot = None if shared else key
            t0 = time.perf_counter()
            first = capacity.get(slot, FIRST_CAPACITY)
            rows = run_group(g, radii, resolution, trajectory, rendered[key], first)
            t1 = time.perf_counter()
            capacity[slot] = max(capacity.get(slot, 0), int(rows[0]["max_points"]))
            write_group(gdir, g, rows)
            timing["groups_s"] = timing.get("groups_s", 0.0) + t1 - t0
            timing["write_s"] = timing.get("write_s", 0.0) + time.perf_counter() - t1
            done += 1
            bar.advance(task)
    rows = write_results(out, todo)
    return {"computed": done, "skipped": len(todo) - len(pending), "rows": rows, **timing}


__all__ = [
    "COLUMNS", "FIRST_CAPACITY", "Group", "MIN_CELL_CAPACITY", "RENDER_AHEAD", "check_sweep",
    "group_label", "groups", "pending_groups", "prepare_sweep",
    "render_scenes", "run_group", "run_sweep", "shared_cloud_capacity", "write_group",
    "write_results", "zms_rows"
]
