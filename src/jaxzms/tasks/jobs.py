"""The jobs behind the `jaxzms` subcommands, as library functions the experiments call too:
each takes its inputs and options, computes, writes its output folder and returns what the CLI
prints (the CLI only parses arguments and prints tables).

    zms_folder      a cloud -> voxel grid -> exact ZMS -> zms outputs (`demo`, `zms`)
    scan_folder     scenes -> rendered views -> cloud + ZMS -> scan outputs (`scan`)
    cloud_folder    real captures (depth images, bags, clouds) -> the same outputs (`cloud`)
    grasp_folder    a cloud -> planned grasps -> grasps.json, grasps.ply (`grasp`)
    trial_folder    a scan or scene -> planned grasps -> trials in physics -> trial files (`trial`)
    clear_folder    a scene -> clutter clearing -> attempts.csv, summary.json (`clear`)
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from jaxzms.cloud import drivers, pipeline
from jaxzms.cloud.capacity import CapacityError
from jaxzms.cloud.outputs import (
    environment,
    write_json,
    write_scan_world,
    write_worlds_summary,
    write_zms_outputs,
)
from jaxzms.cloud.pipeline import CloudConfig, ZmsConfig
from jaxzms.grasping import GraspConfig, write_grasp_meshes
from jaxzms.grasping.planner import PlanContext, PlannerConfig, plan
from jaxzms.io.folders import check_complete, staged_folder
from jaxzms.kernels.checks import at_least, capacity
from jaxzms.sim import scan as sim_scan
from jaxzms.sim import scene_registry
from jaxzms.sim.sensor import SensorConfig


def naming_leaf(err: CapacityError, voxel_size: float) -> CapacityError:
    """A voxel grid's index-range error with the --voxel-size that caused it."""
    return CapacityError(f"--voxel-size {voxel_size:g}: {err}" if "INDEX_RANGE" in str(err) else str(err))


def zms_folder(cloud: np.ndarray, voxel_size: float, radius: float, out: Path, params: dict,
               demo_index: int | None, timings: dict) -> dict:
    """Drop NaN / inf rows, voxelise (if voxel_size > 0), compute exact ZMS, write the zms
    outputs into `out`; returns {"points", "report", "dropped" (non-finite rows)}."""
    at_least("--voxel-size (0: no voxel grid)", voxel_size)
    cloud = np.asarray(cloud, np.float32)
    finite = np.all(np.isfinite(cloud), axis=1)
    stages = {"input": int(len(cloud)), "finite": int(finite.sum())}
    if not finite.any():
        why = f"all {len(cloud):,} rows have NaN or inf coordinates" if len(cloud) else "it is empty"
        raise ValueError(f"{params.get('source', 'the cloud')}: no points to compute on: {why}")
    cloud = cloud[finite]
    t0 = time.perf_counter()
    if voxel_size > 0:
        try:
            cloud = drivers.voxel(cloud, voxel_size)
        except CapacityError as err:
            raise CapacityError(f"--voxel-size {voxel_size:g}: {err}") from None
    stages["voxel"] = int(len(cloud))
    t1 = time.perf_counter()
    report = drivers.zms(cloud, radius)
    timings.update(voxel_s=t1 - t0, zms_s=time.perf_counter() - t1)
    if demo_index is not None and not 0 <= demo_index < len(cloud):
        raise ValueError(f"--demo-index must be in [0, {len(cloud)}), got {demo_index}")
    summary = {"parameters": params, "points_after_stage": stages,
               "points_dropped": {"invalid": stages["input"] - stages["finite"]},
               "timings_s_first_call_includes_compile": timings}
    write_zms_outputs(out, cloud, report, summary, demo_index=demo_index)
    return {"points": len(cloud), "report": report, "dropped": stages["input"] - stages["finite"]}


def check_separate(export_views: Path | None, out: Path) -> None:
    if export_views is not None:
        a, b = export_views.resolve(), out.resolve()
        if a == b or a in b.parents or b in a.parents:
            raise ValueError(f"--export-views {export_views} and --out {out} must be separate folders "
                             "(each is written whole, replacing what was there)")


def export_views(folder: Path, views, config: CloudConfig, depth_unit: float) -> None:
    """Write rendered views as a real capture would be stored (what `jaxzms cloud` reads), as one
    folder: all of it or none (`io.folders.staged_folder`)."""
    from jaxzms.io import captures
    from jaxzms.io.atomic import atomic_open

    with staged_folder(folder, flag="--export-views") as staging:
        for w in range(views.depth.shape[0]):
            target = staging if views.depth.shape[0] == 1 else staging / f"world_{w:03d}"
            target.mkdir(parents=True, exist_ok=True)
            for v, d in enumerate(views.depth[w]):
                if depth_unit > 0:
                    captures.write_depth_png(target / f"view_{v + 1:02d}.png", d, depth_unit)
                else:
                    with atomic_open(target / f"view_{v + 1:02d}.npy", "wb") as f:
                        np.save(f, np.nan_to_num(d, nan=0.0, posinf=0.0).astype(np.float32))
            captures.write_intrinsics(target / "intrinsics.json", config.intrinsics, depth_unit or None)
            captures.write_poses(target / "poses.json", views.poses[w])
            qpos = views.qpos[w] if views.qpos.ndim == 3 else views.qpos
            captures.write_joints(target / "joints.csv", qpos)


def write_scan(out: Path, scenes, views, cloud, info, params, config, parameters: dict, t_start: float,
               settle_s: float = 0.0, progress: bool = False):
    """Each world's outputs (OUT, or OUT/world_NNN/ for several worlds, then OUT/summary.json
    listing them), as one folder: all of it or none (`io.folders.staged_folder`)."""
    from rich.console import Console
    from rich.progress import track

    many = len(scenes) > 1
    with staged_folder(out) if many else contextlib.nullcontext(out) as folder:
        for w in track(range(len(scenes)), description="writing", console=Console(stderr=True),
                       disable=not (many and progress)):
            top = {"scene": scenes[w].name, "objects": [o.to_json() for o in scenes[w].objects]}
            if scenes[w].settle is not None:
                top["settle"] = scenes[w].settle.to_json()
            per_view = [{"qpos": views.qpos[w][v].tolist(), "object_pixels": int(views.object_pixels[w, v])}
                        for v in range(views.depth.shape[1])]
            timings = {"scenes_all_worlds": settle_s, "render_all_worlds": views.render_s,
                       "worlds": len(scenes), "total_so_far": time.perf_counter() - t_start}
            extras = {"depth": views.depth[w], "camera_poses": views.poses[w], "qpos": views.qpos[w],
                      "object_pixels": views.object_pixels[w]}
            if views.true_poses is not None:  # the sensor reported other poses than the truth
                extras["true_camera_poses"] = views.true_poses[w]
            target = folder / f"world_{w:03d}" if many else folder
            write_scan_world(target, cloud, w, info, params, config, top=top, parameters=parameters,
                             per_view=per_view, timings=timings, extras=extras)
        if many:
            write_worlds_summary(folder, [f"world_{w:03d}" for w in range(len(scenes))],
                                 {"scenes": [s.name for s in scenes]})


def scan_folder(scenes, out: Path, *, params: ZmsConfig, config: CloudConfig, trajectory: str = "thesis",
                resolution: str = "640x480", renderer: str = "auto", depth_unit: float = 0.0, seed: int = 0,
                export_views_to: Path | None = None, scene_parameters: dict | None = None,
                t_start: float | None = None, sensor: SensorConfig = SensorConfig.ideal()):
    """Scan `scenes` (one batch of worlds, made since `t_start`) at a D435 `resolution` and
    write their outputs into `out`: render, pass the views through `sensor` (seeded by `seed`;
    `sim.sensor.sensor_by_name` gives the presets), quantise depth to `depth_unit`
    (if > 0), export the views (if asked), build the clouds and ZMS. Returns (views, ScanCloud,
    RunInfo, config)."""
    from jaxzms.kernels.camera import Intrinsics

    t_start = time.perf_counter() if t_start is None else t_start
    at_least("--depth-unit", depth_unit)
    check_separate(export_views_to, out)
    settle_s = time.perf_counter() - t_start
    config = dataclasses.replace(config, intrinsics=Intrinsics.d435(*map(int, resolution.split("x"))))
    config = sim_scan.fusion_for(scenes, config, sensor)
    sim_scan.check_sensor(config, sensor)
    views = sim_scan.render_views(scenes, config, trajectory, renderer=renderer, progress=len(scenes) > 1)
    views = sim_scan.sense_views(views, config, sensor, seed=seed)
    if depth_unit > 0:
        from jaxzms.io.captures import quantize_depth

        views.depth = quantize_depth(views.depth, depth_unit)
    if export_views_to is not None:
        export_views(export_views_to, views, config, depth_unit)
    try:
        cloud, info = pipeline.run_scan_clouds(views.depth, views.poses, params.voxel_size, params.radius,
                                               config, seed=seed)
    except CapacityError as err:
        raise naming_leaf(err, params.voxel_size) from None
    parameters = {"trajectory": trajectory, "renderer": sim_scan.choose_renderer(renderer),
                  "resolution": resolution, "depth_unit_m": depth_unit, "seed": seed,
                  "sensor": sensor.to_json(), **(scene_parameters or {})}
    write_scan(out, scenes, views, cloud, info, params, config, parameters, t_start, settle_s,
               progress=len(scenes) > 1)
    return views, cloud, info, config


def read_views(depth=(), intrinsics=None, poses=None, joints=None, bag=None, depth_topic=None,
               info_topic=None, cloud_topic=None, clouds=(), base_frame="base_link", depth_scale=None):
    """Views of `jaxzms cloud`'s one source: captures.DepthViews, or a list of point arrays."""
    from jaxzms.io import captures

    if sum([bool(depth), bag is not None, bool(clouds)]) != 1:
        raise ValueError("give exactly one of --depth, --bag or --clouds")
    if depth:
        if intrinsics is None:
            raise ValueError("--depth needs --intrinsics")
        return captures.read_depth_views(depth, intrinsics, poses_file=poses, joints_file=joints,
                                         depth_scale=depth_scale,
                                         pose_from_joints=sim_scan.camera_poses_from_joints)
    if bag is not None:
        from jaxzms.io import bags

        return bags.read_bag(bag, depth_topic=depth_topic, info_topic=info_topic, cloud_topic=cloud_topic,
                             base_frame=base_frame, depth_scale=0.001 if depth_scale is None else depth_scale)
    return captures.read_point_views(clouds)


def cloud_of_views(views, params: ZmsConfig, config: CloudConfig):
    """(ScanCloud, RunInfo, the config used, source kind, extra npz arrays) of captured views."""
    from jaxzms.io import captures

    try:
        if isinstance(views, captures.DepthViews):
            config = dataclasses.replace(config, intrinsics=views.intrinsics)
            res, info = pipeline.run_scan_clouds(views.depth[None], views.poses[None], params.voxel_size,
                                                 params.radius, config)
            return res, info, config, "depth", {"depth": views.depth, "camera_poses": views.poses}
        if config.fusion == "tsdf":
            raise ValueError(f"--fusion {config.fusion} fuses depth images (--depth, or a bag's depth "
                             "topic); point clouds have no rays to fuse along")
        pts, valid = captures.pad_views(views)
        res, info = pipeline.run_point_views(pts[None], valid[None], params.voxel_size, params.radius, config)
    except CapacityError as err:
        raise naming_leaf(err, params.voxel_size) from None
    return res, info, config, "points", {}


def cloud_folder(out: Path, *, params: ZmsConfig, config: CloudConfig, **sources) -> dict:
    """Assemble real captures (`read_views`'s keyword sources) into `out` as `scan_folder` does;
    returns {"views", "points", "seconds"}."""
    t0 = time.perf_counter()
    views = read_views(**sources)
    read_s = time.perf_counter() - t0
    res, info, config, kind, extras = cloud_of_views(views, params, config)
    depth, bag, depth_scale = sources.get("depth"), sources.get("bag"), sources.get("depth_scale")
    names = (getattr(views, "sources", None) or [str(c) for c in sources.get("clouds", ())]
             or [f"{bag}:{sources.get('cloud_topic')}"] * len(views))
    if depth and depth_scale is None:  # the scale the images were read with, for summary.json
        from jaxzms.io.captures import read_intrinsics

        depth_scale = read_intrinsics(sources["intrinsics"])[1]
    elif bag is not None and depth_scale is None:
        depth_scale = 0.001
    rows = None if kind == "depth" else sum(len(v) for v in views)
    frame = sources.get("base_frame", "base_link")
    write_scan_world(out, res, 0, info, params, config, top={"source": kind},
                     parameters={"base_frame": frame, "depth_scale": depth_scale},
                     per_view=[{"from": s} for s in names], timings={"read": read_s}, extras=extras,
                     input_rows=rows)
    return {"views": len(names), "points": int(res.count[0]), "seconds": time.perf_counter() - t0}


def grasp_folder(cloud: Path, out: Path, config: GraspConfig, *, exhaustive: bool = False,
                 planner: PlannerConfig = PlannerConfig.for_command("grasp")):
    """Plan grasps on a cloud file or scan folder (`planner.plan`; a scan folder's views are not
    read, so no unknown space); write grasps.json and grasps.ply into `out`. Returns the GraspSet."""
    from jaxzms import io

    path = cloud / "cloud.pcd" if cloud.is_dir() else cloud
    result, info = plan(io.read_cloud(path), config, planner, exhaustive=exhaustive)
    info.pop("unknown_points")
    out.mkdir(parents=True, exist_ok=True)
    doc = result.to_json(config)
    doc.update(source=str(path), environment=environment(), plan=info)
    write_json(out / "grasps.json", doc)
    write_grasp_meshes(out / "grasps.ply", result, config.gripper)
    return result


def scene_and_cloud(scan_dir: Path | None, scenes: list, *, sensor: SensorConfig | str = "ideal",
                    fusion: str = "auto", config: CloudConfig = CloudConfig(), seed: int = 0):
    """(scene, cloud, its source, views or None): read from a `jaxzms scan` folder, or the first
    of `scenes` scanned here with the scan's defaults, through `sensor` (a `SensorConfig` or a
    preset's name; seeded by `seed`) and `config` with `fusion` (its views: for the unknown
    space, as the sensor reported them)."""
    from jaxzms import io
    from jaxzms.sim.sensor import sensor_by_name

    sensor = sensor_by_name(sensor) if isinstance(sensor, str) else sensor
    config = dataclasses.replace(config, fusion=fusion)
    if scan_dir is not None:
        if not sensor.is_ideal or config.fusion == "tsdf":
            raise ValueError("--sensor and --fusion apply to a scan made here, not to SCAN_DIR's "
                             "(scan it with `jaxzms scan --sensor ... --fusion ...`)")
        summary = json.loads((check_complete(scan_dir) / "summary.json").read_text())
        return scene_registry.scene_of_scan(summary), io.read_cloud(scan_dir), str(scan_dir), None
    config = sim_scan.fusion_for(scenes[:1], config, sensor)
    views, cloud = sim_scan.scan_cloud(scenes[0], config, sensor=sensor, seed=seed)
    kind = config.fusion_json()["kind"]
    how = "" if sensor.is_ideal and not config.fuses else f" ({sensor.name}, fusion {kind})"
    return scenes[0], cloud, f"scanned {scenes[0].name}{how}", views


def trial_folder(out: Path, sc, cloud, source: str, grasp_config: GraspConfig, trial_config, *,
                 backend: str = "mujoco", trials_per_grasp: int = 1, seed: int = 0,
                 planner: PlannerConfig = PlannerConfig.for_command("trial"), views=None,
                 t_start: float | None = None) -> dict:
    """Plan grasps on `cloud` (`planner.plan`: the unknown space of `views` with the planner's
    occlusion, its types, ranker and rerankers), execute them in `sc` and write the trial files
    and grasps.json into `out` (one staged folder); returns the summary."""
    from jaxzms.tasks import trials

    t_start = time.perf_counter() if t_start is None else t_start
    capacity("--trials-per-grasp", trials_per_grasp)
    grasps, info = plan(cloud, grasp_config, planner, views=views, cloud_config=CloudConfig(),
                        context=PlanContext(trial=trial_config, seed=seed))
    if not len(grasps.score):
        raise ValueError(f"no feasible grasp on {source} (tried {', '.join(info['tried'])}; rejected by "
                         f"the first: {grasps.rejected})")
    results = trials.run_grasp_trials(sc, grasps, trial_config, backend=backend,
                                            trials_per_grasp=trials_per_grasp, seed=seed)
    unknown = info.pop("unknown_points", None)
    results = results._replace(first_contact_in=trials.attribute_first_contacts(
        results, grasps.cloud, unknown, voxel=grasp_config.voxel_size or 0.004))
    doc = grasps.to_json(grasp_config)
    extra = {"scene": sc.name, "source": source, "grasp_config": doc["config"],
             "grasp_types": sorted(set(map(str, grasps.type))),
             "objects": [o.to_json() for o in sc.objects], "plan": info,
             "settle": sc.settle.to_json() if sc.settle else None, "seconds": time.perf_counter() - t_start}
    with staged_folder(out) as staging:
        write_json(staging / "grasps.json", doc)
        paths = trials.write_trials(staging, results, grasps, extra, config=trial_config, scene=sc)
    return paths["summary"]


def clear_folder(out: Path, sc, config) -> dict:
    """Clear `sc`'s bench (`clearing.clear_bench`, with a progress bar) and write its folder;
    returns summary.json's document."""
    from jaxzms.tasks import clearing

    t0 = time.perf_counter()
    run = clearing.clear_bench(sc, config, progress=True)
    return clearing.write_clearing(out, run, sc, {"seconds": time.perf_counter() - t0})


def voxel_file(cloud: Path, out: Path, voxel_size: float) -> dict:
    """Voxel-grid a cloud file into `out` (.pcd or .ply); returns {"input", "finite", "voxels"}."""
    from jaxzms import io

    points, fields = io.read_cloud_fields(cloud)  # fields beyond xyz are carried (PCL averages them)
    finite = int(np.all(np.isfinite(points), axis=1).sum())
    if finite == 0:
        why = f"all {len(points):,} rows have NaN or inf coordinates" if len(points) else "it is empty"
        raise ValueError(f"{cloud}: no points to voxelise: {why}")
    try:
        down, fields = drivers.voxel_fields(points, voxel_size, fields)
    except CapacityError as err:
        raise CapacityError(f"--voxel-size {voxel_size:g}: {err}") from None
    io.write_cloud(out, down, fields=fields)
    return {"input": len(points), "finite": finite, "voxels": len(down)}


def scan_rows(scenes, cloud, most: int = 8) -> list[dict]:
    """Per world (the first `most`): scene name, points and mean |n_rho| (m, NaN if empty)."""
    rows = []
    for w in range(min(len(scenes), most)):
        n = int(cloud.count[w])
        norm = np.linalg.norm(cloud.zms.shift[w][:n], axis=1)
        rows.append({"world": w, "scene": scenes[w].name, "points": n,
                     "mean_norm_m": float(norm.mean()) if n else float("nan")})
    return rows


def sweep_folder(out: Path, todo, radii, *, resolution: str, trajectory: str, ray: str | None) -> dict:
    """`zms_sweep.run_sweep` of the groups, or `ray_cluster.run_sweep` on Ray when `ray` is given."""
    from jaxzms.sweeps import zms_sweep as sw

    size = tuple(map(int, resolution.split("x")))
    if ray is None:
        return sw.run_sweep(out, todo, radii, resolution=size, trajectory=trajectory)
    from jaxzms.sweeps import ray_cluster

    ray_cluster.driver_on_cpu()
    return ray_cluster.run_sweep(out, todo, radii, ray=ray, resolution=size, trajectory=trajectory)


def scan_source(scene: str, radius: float, layout: str = "drop"):
    """A viewer source from a fresh scan of `scene` (1 mm leaf)."""
    from jaxzms.viewer import app as viewer

    config = CloudConfig()
    views = sim_scan.render_views([scene_registry.named_scene(scene, layout=layout)], config)
    res, _ = pipeline.run_scan_clouds(views.depth, views.poses, ZmsConfig.voxel_size, radius, config)
    n = int(res.count[0])
    return viewer.Source(res.points[0][:n], name=scene, camera_poses=views.poses[0], qpos=views.qpos,
                         intrinsics=(config.intrinsics.width, config.intrinsics.height))


__all__ = [
    "check_separate", "clear_folder", "cloud_folder", "cloud_of_views", "export_views", "grasp_folder",
    "naming_leaf", "read_views", "scan_folder", "scan_rows", "scan_source", "scene_and_cloud",
    "sweep_folder", "trial_folder", "voxel_file", "write_scan", "zms_folder"
]
