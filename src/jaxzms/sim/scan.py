"""Scanning scenes: render the views of many worlds, pass them through the sensor model, then
run the batched cloud pipeline."""

from __future__ import annotations

import dataclasses
import functools
import os
import time
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from jaxzms.cloud import pipeline
from jaxzms.sim import render, scan_poses
from jaxzms.sim import scene as scn
from jaxzms.sim.sensor import SensorConfig, SensorReading, sense

SENSOR_STREAM = 0x5E2502
"""Folded into the scan's seed for the sensor's key stream (the pipeline's `noise_px` draws from
the seed itself), so the sensor's draws and the old noise never share numbers."""

MIN_OBJECT_PIXELS = 200
"""A view that sees fewer object pixels than this does not see the object region."""


@dataclasses.dataclass
class ScanViews:
    """Rendered views of several worlds.

    Attributes:
      depth: (B, V, H, W) float32 z-depth, metres.
      poses: (B, V, 4, 4) optical -> base_link.
      qpos: (V, 6) or (B, V, 6) joint poses.
      object_pixels: (B, V) pixels whose ray hit an object.
      render_s: wall time of the rendering.
      true_poses: (B, V, 4, 4) the poses the depth was rendered from, where a sensor model
        reported others in `poses` (`sense_views`); None: `poses` are the true ones.
      sensor: the sensor model `depth` and `poses` went through (ideal: the renderer's).
    """

    depth: np.ndarray
    poses: np.ndarray
    qpos: np.ndarray
    object_pixels: np.ndarray
    render_s: float
    true_poses: np.ndarray | None = None
    sensor: SensorConfig = SensorConfig.ideal()


def view_poses(model, scene: scn.Scene, kind: str) -> np.ndarray:
    """(V, 6) capture poses: 'thesis' (Appendix C) or 'look-at' (IK, six views 60 degrees apart)."""
    if kind == "thesis":
        return scan_poses.THESIS_VIEWS.copy()
    if kind == "look-at":
        centre = (
            np.mean([[o.xy[0], o.xy[1], 0.05] for o in scene.objects], axis=0)
            if scene.objects
            else [0.4, 0, 0.05]
        )
        return scan_poses.look_at_views(model, centre)
    raise ValueError(f"trajectory must be 'thesis' or 'look-at', got {kind!r}")


def choose_renderer(renderer: str) -> str:
    """'auto' -> 'warp' where warp-lang and a GPU are present, else 'mujoco'."""
    if renderer == "auto":
        import jax

        return "warp" if render.warp_available() and jax.default_backend() == "gpu" else "mujoco"
    if renderer not in ("mujoco", "warp"):
        raise ValueError(f"renderer must be 'auto', 'mujoco' or 'warp', got {renderer!r}")
    if renderer == "warp" and not render.warp_available():
        raise ValueError("renderer 'warp' needs warp-lang: pip install 'jaxzms[warp]'")
    return renderer


def render_views(
    scenes: list[scn.Scene],
    config: pipeline.CloudConfig,
    kind: str = "thesis",
    *,
    renderer: str = "mujoco",
    progress: bool = False,
) -> ScanViews:
    """Render every scene's views: C MuJoCo rays (CPU), or the MJX Warp batch renderer (every
    world x view in one call of one pool model, `pool.render_pool`).

    The object-pixel check (does each view see the objects?) always uses C MuJoCo rays on a
    coarse 80 x 60 grid of the same camera, so it costs little whatever renders the depth.
    """
    from rich.progress import track

    from jaxzms.kernels.camera import Intrinsics

    renderer = choose_renderer(renderer)
    t0 = time.perf_counter()
    k = config.intrinsics
    coarse = Intrinsics(
        k.fx * 80 / k.width,
        k.fy * 60 / k.height,
        (80 - 1) / 2 + (k.cx - (k.width - 1) / 2) * 80 / k.width,
        (60 - 1) / 2 + (k.cy - (k.height - 1) / 2) * 60 / k.height,
        80,
        60,
    )
    scale = k.width * k.height / (80 * 60)

    def prepare(s):
        model = s.model()
        return model, view_poses(model, s, kind)

    def one_view(job):  # one view of one scene: its own MjData, so views render in parallel
        model, q = job
        if renderer == "mujoco":
            d, g = render.depth_mujoco(model, q[None], k, with_geom=True)
        else:
            d = None
            _, g = render.depth_mujoco(model, q[None], coarse, with_geom=True)
        seen = np.isin(g, np.flatnonzero(model.geom_group == 2)).sum(axis=(1, 2))
        if renderer != "mujoco":
            seen = (seen * scale).astype(int)
        return (None if d is None else d[0]), seen[0]

    # C MuJoCo's ray casting releases the GIL: views render on threads, one per core.
    workers = max(1, os.cpu_count() or 1)
    with ThreadPoolExecutor(workers) as pool:
        prepared = list(pool.map(prepare, scenes))
        jobs = [(model, q) for model, qs in prepared for q in qs]
        rendered = list(
            track(
                pool.map(one_view, jobs),
                total=len(jobs),
                description="rendering",
                disable=not progress,
                transient=True,
            )
        )
    done, at = [], 0
    for model, qs in prepared:
        views = rendered[at : at + len(qs)]
        at += len(qs)
        d = None if renderer != "mujoco" else np.stack([v[0] for v in views])
        done.append((model, qs, d, np.array([v[1] for v in views]), render.camera_poses(model, qs)))
    models, qposes, depth, obj, poses = (list(column) for column in zip(*done))
    if renderer == "warp":
        # Every world x view in one Warp call: the worlds' objects are copies in one pool model.
        from jaxzms.sim import pool as sim_pool

        pool = sim_pool.pool_model(scenes)
        depth = list(sim_pool.render_pool(pool, scenes, np.stack(qposes), k, renderer="warp"))
    return ScanViews(
        np.stack(depth), np.stack(poses), np.stack(qposes), np.stack(obj), time.perf_counter() - t0
    )


def blind_views(views: ScanViews) -> list[tuple[int, int, int]]:
    """(world, view, object pixels) of every view that sees fewer than MIN_OBJECT_PIXELS."""
    return [(int(w), int(v), int(views.object_pixels[w, v]))
            for w, v in zip(*np.nonzero(views.object_pixels < MIN_OBJECT_PIXELS))]


def camera_poses_from_joints(joints) -> np.ndarray:
    """(V, 4, 4) camera_depth_optical_frame -> base_link poses of the workcell's UR5 + D435 at
    (V, 6) joint angles (radians): the kinematics `jaxzms.io.captures.read_depth_views` takes
    for a joints file."""
    return render.camera_poses(scn.Scene("ur5", ()).model(), np.asarray(joints, float))


def sensor_keys(seed: int, worlds: int):
    """(worlds,) PRNG keys of the sensor, one per world: world w's draws depend on the seed and
    w only, not on how many worlds share the batch."""
    import jax
    import jax.numpy as jnp

    base = jax.random.fold_in(jax.random.PRNGKey(seed), SENSOR_STREAM)
    return jax.vmap(lambda w: jax.random.fold_in(base, w))(jnp.arange(worlds))


@functools.cache
def _sense_worlds(intrinsics, sensor: SensorConfig):
    import jax

    return jax.jit(jax.vmap(functools.partial(sense, intrinsics=intrinsics, config=sensor)))


def check_sensor(config: pipeline.CloudConfig, sensor: SensorConfig) -> None:
    """ValueError if both the cloud config's old `noise_px` and the sensor add disparity noise."""
    if config.noise_px > 0 and sensor.disparity_noise_px > 0:
        raise ValueError(
            f"noise_px {config.noise_px:g} and the sensor's disparity noise "
            f"{sensor.disparity_noise_px:g} px would add noise twice: set one of them (noise_px is "
            "the ideal sensor's noise, kept for old scans)"
        )


def read_sensor(views: ScanViews, config: pipeline.CloudConfig, sensor: SensorConfig, *,
                seed: int = 0) -> SensorReading:
    """`sensor.sense` of every world of rendered (ideal) views, one jitted call batched over
    worlds (key `sensor_keys(seed, worlds)`), as NumPy: depth, reported poses and the masks."""
    import jax

    check_sensor(config, sensor)
    keys = sensor_keys(seed, len(views.depth))
    fn = _sense_worlds(config.intrinsics, sensor)
    return SensorReading(*jax.device_get(fn(np.asarray(views.depth, np.float32),
                                            np.asarray(views.poses, np.float32), key=keys)))


def sense_views(views: ScanViews, config: pipeline.CloudConfig, sensor: SensorConfig, *,
                seed: int = 0) -> ScanViews:
    """The views as `sensor` reports them (`read_sensor`): its depth, and its poses in `poses`
    with the rendered ones kept in `true_poses`. The ideal sensor returns `views` itself."""
    check_sensor(config, sensor)
    if sensor.is_ideal:
        return views
    reading = read_sensor(views, config, sensor, seed=seed)
    truth = views.poses if views.true_poses is None else views.true_poses
    return dataclasses.replace(views, depth=reading.depth, poses=reading.poses, true_poses=truth,
                               sensor=sensor)


def outside_fusion_box(scenes, tsdf) -> list[str]:
    """The objects of `scenes` whose mesh, as placed, reaches past the TSDF's box in the bench
    plane (base_link x, y), each as "name over x a..b, y c..d" in metres: empty when fusing
    loses none."""
    from jaxzms.sim.meshes import mesh_vertices

    lo, hi = np.asarray(tsdf.box_lower[:2]), np.asarray(tsdf.box_upper[:2])
    out = []
    for scene in scenes:
        for obj in scene.objects:
            v = obj.world_vertices(mesh_vertices(obj.mesh_file))[:, :2] - scn.BASE_IN_WORLD[:2]
            a, b = v.min(0), v.max(0)
            if np.any(a < lo) or np.any(b > hi):
                out.append(f"{obj.name} over x {a[0]:.3f}..{b[0]:.3f}, y {a[1]:.3f}..{b[1]:.3f}")
    return out


def inside_fusion_box(scenes, tsdf) -> bool:
    """Whether every object of `scenes` (its placed mesh in the bench plane) lies inside the
    TSDF's box (base_link x, y), so that fusing loses no object."""
    return not outside_fusion_box(scenes, tsdf)


def fusion_for(scenes, config: pipeline.CloudConfig, sensor: SensorConfig) -> pipeline.CloudConfig:
    """`config` with its "auto" fusion decided for a scan of `scenes` through `sensor`: the TSDF
    where the sensor is not the ideal one (or `noise_px` > 0), each view's points for exact
    depth. The TSDF's box: the config's where it holds every object; where the default
    object-place box does not, the clutter workspace's (`pipeline.WORKSPACE_BOX`: piles and
    packed scenes); where that does not either, the workspace's with the views' own points
    outside it kept unfused beside the fused surface (`TsdfConfig.outside = "views"`, with a
    warning naming the objects that reach past)."""
    if config.fusion != "auto":
        return config
    noisy = not sensor.is_ideal or config.noise_px > 0
    if not noisy:
        return config
    if not inside_fusion_box(scenes, config.tsdf):
        wide = config.tsdf.over_workspace()
        past = outside_fusion_box(scenes, wide)
        if past:
            warnings.warn(f"the scene reaches past the TSDF's box {wide.box_lower[:2]} - "
                          f"{wide.box_upper[:2]} (CloudConfig.tsdf.box_lower / box_upper): "
                          f"{', '.join(past[:3])}; there the views' own points are kept, unfused "
                          "(--tsdf-box-lower / --tsdf-box-upper with a wider box fuses them)", stacklevel=3)
            wide = dataclasses.replace(wide, outside="views",
                                       outside_noise_px=max(sensor.disparity_noise_px, config.noise_px))
        config = dataclasses.replace(config, tsdf=wide)
    return config.with_noisy_depth(noisy)


def scan_cloud(scene: scn.Scene, config: pipeline.CloudConfig = pipeline.CloudConfig(),
               params: pipeline.ZmsConfig = pipeline.ZmsConfig(), *,
               sensor: SensorConfig = SensorConfig.ideal(), seed: int = 0):
    """(ScanViews, (N, 3) cloud in base_link) of one scene, scanned as `jaxzms scan` does:
    rendered, seen through `sensor` (seeded by `seed`, as is `config.noise_px`), assembled
    (fused where `config.fusion` is "auto" and the sensor is not the ideal one)."""
    config = fusion_for([scene], config, sensor)
    views = sense_views(render_views([scene], config), config, sensor, seed=seed)
    res, _ = pipeline.run_scan_clouds(views.depth, views.poses, params.voxel_size, params.radius, config,
                                      seed=seed)
    return views, res.points[0][: int(res.count[0])]


__all__ = [
    "MIN_OBJECT_PIXELS", "SENSOR_STREAM", "ScanViews", "camera_poses_from_joints", "check_sensor",
    "choose_renderer", "fusion_for", "inside_fusion_box", "outside_fusion_box", "read_sensor", "render_views",
    "scan_cloud", "sense_views", "sensor_keys", "view_poses"
]
