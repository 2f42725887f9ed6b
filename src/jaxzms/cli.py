"""The `jaxzms` command line: one subcommand per job (`jaxzms --help` lists them).

Each subcommand is a function whose options are the library's own config dataclasses
(`CloudConfig`, `ZmsParams`, `GraspConfig`): tyro reads their fields, defaults and attribute
docstrings, so a flag has one default and one help text, the library's. Only what a command
alone has (files, scenes, output folders) is declared here. Errors of the library (bad input,
missing files, capacities that cannot grow) reach `main`, which turns them into one line and a
non-zero exit.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import tyro

from jaxzms.grasp import GraspConfig
from jaxzms.gripper import GRIPPER_BY_NAME, Gripper
from jaxzms.pipeline import CloudConfig, ZmsParams
from jaxzms.sim.gripper_model import GripperPhysics

Resolution = Literal["1280x720", "848x480", "640x480", "424x240"]
Layout = Literal["drop", "grid"]


def _console():
    from rich.console import Console

    return Console(stderr=True)


def _process(cloud: np.ndarray, voxel_size: float, radius: float, out: Path, params: dict,
             demo_index: int | None, timings: dict) -> dict:
    """Drop NaN / inf rows, voxelise (if voxel_size > 0), compute exact ZMS, write outputs,
    return the summary."""
    from jaxzms import host
    from jaxzms.capacity import CapacityError
    from jaxzms.kernels.checks import at_least
    from jaxzms.outputs import write_zms_outputs

    at_least("--voxel-size (0: no voxel grid)", voxel_size)
    cloud = np.asarray(cloud, np.float32)
    finite = np.all(np.isfinite(cloud), axis=1)
    stages = {"input": int(len(cloud)), "finite": int(finite.sum())}
    if not finite.any():
        why = f"all {len(cloud):,} rows have NaN or inf coordinates" if len(cloud) else "it is empty"
        raise ValueError(f"{params.get('source', 'the cloud')}: no points to compute on: {why}")
    if not finite.all():
        _console().print(f"[yellow]dropped {len(cloud) - stages['finite']:,} of {len(cloud):,} rows with NaN "
                         "or inf coordinates")
        cloud = cloud[finite]
    t0 = time.perf_counter()
    if voxel_size > 0:
        try:
            cloud = host.voxel(cloud, voxel_size)
        except CapacityError as err:
            raise CapacityError(f"--voxel-size {voxel_size:g}: {err}") from None
    stages["voxel"] = int(len(cloud))
    t1 = time.perf_counter()
    report = host.zms(cloud, radius)
    t2 = time.perf_counter()
    timings.update(voxel_s=t1 - t0, zms_s=t2 - t1)
    if demo_index is not None and not 0 <= demo_index < len(cloud):
        raise ValueError(f"--demo-index must be in [0, {len(cloud)}), got {demo_index}")
    summary = {"parameters": params, "points_after_stage": stages,
               "points_dropped": {"invalid": stages["input"] - stages["finite"]},
               "timings_s_first_call_includes_compile": timings}
    write_zms_outputs(out, cloud, report, summary, demo_index=demo_index)
    return {"points": len(cloud), "report": report}


def _print_result(out: Path, result: dict, timings: dict) -> None:
    from rich.table import Table

    report = result["report"]
    norm = report.norm
    table = Table(title=f"ZMS at rho = {report.radius * 1e3:g} mm")
    for col in ("points", "mean ball", "mean |n_rho| (mm)", "max |n_rho| (mm)", "cell capacity", "time (s)"):
        table.add_column(col, justify="right")
    table.add_row(
        f"{result['points']:,}",
        f"{report.count.mean():.1f}" if result["points"] else "-",
        f"{norm.mean() * 1e3:.4f}" if result["points"] else "-",
        f"{norm.max(initial=0) * 1e3:.4f}",
        str(report.cell_capacity),
        f"{sum(timings.values()):.2f}",
    )
    console = _console()
    console.print(table)
    console.print(f"wrote {out}/: cloud.pcd zms_array.txt zm_cloud.pcd results.npz summary.json")


def demo(
    out: Path = Path("out/demo"),
    voxel_size: float = 0.001,
    radius: float = 0.008,
    seed: int = 0,
    demo_index: int | None = 7,
) -> None:
    """Generate a tabletop cloud (soda can, ball, cube), voxelise it and compute its ZMS.

    Writes cloud.pcd (with a zms_norm field), zms_array.txt, zm_cloud.pcd (cloud white, ZM points
    black), zms_demo.pcd (one point's ball), results.npz and summary.json into OUT.

    Args:
      out: output folder.
      voxel_size: voxel grid leaf, metres (0 to skip).
      radius: ZMS ball radius rho, metres.
      seed: random seed of the generated cloud.
      demo_index: point whose ball goes to zms_demo.pcd (the thesis used 7); None to skip.
    """
    from jaxzms.shapes import demo_scene

    t0 = time.perf_counter()
    cloud = demo_scene(seed=seed)
    timings = {"generate_s": time.perf_counter() - t0}
    params = {"source": "generated demo scene", "seed": seed, "voxel_size_m": voxel_size, "radius_m": radius}
    result = _process(cloud, voxel_size, radius, out, params, demo_index, timings)
    _print_result(out, result, timings)


def zms(
    cloud: Annotated[Path, tyro.conf.Positional],
    out: Path = Path("out/zms"),
    voxel_size: float = 0.0,
    radius: float = 0.008,
    demo_index: int | None = None,
) -> None:
    """Compute the ZMS of a cloud file (.pcd, .ply, .npy, .xyz), optionally voxelising first.

    Writes the same files as `demo` into OUT.

    Args:
      cloud: input point cloud file.
      out: output folder.
      voxel_size: voxel grid leaf, metres (0: use the cloud as it is).
      radius: ZMS ball radius rho, metres.
      demo_index: point whose ball goes to zms_demo.pcd; None to skip.
    """
    from jaxzms import io

    t0 = time.perf_counter()
    points = io.read_cloud(cloud)
    timings = {"read_s": time.perf_counter() - t0}
    params = {"source": str(cloud), "voxel_size_m": voxel_size, "radius_m": radius}
    result = _process(points, voxel_size, radius, out, params, demo_index, timings)
    _print_result(out, result, timings)


def voxel(
    cloud: Annotated[Path, tyro.conf.Positional],
    out: Path,
    voxel_size: float = 0.001,
) -> None:
    """Voxel-grid downsample a cloud file (PCL VoxelGrid semantics) and write .pcd or .ply.

    Args:
      cloud: input point cloud file (.pcd, .ply, .npy, .xyz).
      out: output file, .pcd or .ply.
      voxel_size: leaf size, metres.
    """
    from jaxzms import host, io
    from jaxzms.capacity import CapacityError

    points = io.read_cloud(cloud)
    finite = int(np.all(np.isfinite(points), axis=1).sum())
    if finite == 0:
        why = f"all {len(points):,} rows have NaN or inf coordinates" if len(points) else "it is empty"
        raise ValueError(f"{cloud}: no points to voxelise: {why}")
    try:
        down = host.voxel(points, voxel_size)
    except CapacityError as err:
        raise CapacityError(f"--voxel-size {voxel_size:g}: {err}") from None
    io.write_cloud(out, down)
    if finite < len(points):
        _console().print(f"[yellow]dropped {len(points) - finite:,} rows with NaN or inf coordinates")
    _console().print(f"{finite:,} points -> {len(down):,} voxels at {voxel_size * 1e3:g} mm: {out}")


def _warn_blind(views) -> None:
    from jaxzms.sim import scan as sim_scan

    console = _console()
    for w, v in zip(*np.nonzero(views.object_pixels < sim_scan.MIN_OBJECT_PIXELS)):
        seen = views.object_pixels[w, v]
        console.print(f"[yellow]warning: world {w} view {v + 1} sees only {seen} object pixels")


def _scan_table(scenes, views, cloud, info, resolution: str) -> None:
    from rich.table import Table

    table = Table(title=f"scan: {len(scenes)} world(s) x {views.depth.shape[1]} views at {resolution}")
    for col in ("world", "scene", "points", "mean |n_rho| (mm)", "render (s)", "compile (s)", "pipeline (s)"):
        table.add_column(col, justify="right")
    for w in range(min(len(scenes), 8)):
        n = int(cloud.count[w])
        norm = np.linalg.norm(cloud.zms.shift[w][:n], axis=1)
        table.add_row(
            str(w),
            scenes[w].name,
            f"{n:,}",
            f"{norm.mean() * 1e3:.4f}" if n else "-",
            f"{views.render_s:.2f}",
            f"{info.compile_s:.2f}",
            f"{info.run_s:.2f}",
        )
    _console().print(table)


def scan(
    scene: str = "soda_can",
    object: Path | None = None,
    object_scale: float = 1.0,
    worlds: int = 1,
    seed: int = 0,
    layout: Layout = "drop",
    clutter_objects: int = 15,
    trajectory: Literal["thesis", "look-at"] = "thesis",
    resolution: Resolution = "640x480",
    depth_unit: float = 0.0,
    renderer: Literal["auto", "mujoco", "warp"] = "auto",
    export_views: Path | None = None,
    out: Path = Path("out/scan"),
    params: ZmsParams = ZmsParams(),
    config: CloudConfig = CloudConfig(),
) -> None:
    """Scan a simulated workcell scene: six depth views, assembled cloud, voxel grid, ZMS.

    The UR5 moves through the thesis's poses (or a look-at trajectory), the wrist D435 takes a
    depth image at each, and the views are deprojected, cropped, voxelised, assembled in
    base_link, voxelised again and given their ZMS, all in one jitted function batched over
    worlds. Writes cloud.pcd, zms_array.txt, zm_cloud.pcd, results.npz and summary.json into
    OUT (OUT/world_NNN/ for several worlds).

    Args:
      scene: an object name (soda_can, bowl, cube, two_cubes, mug, door_handle, gear, disk,
        drill) for one object at world (0.4, 0, 1), or "clutter" for --clutter-objects random
        objects.
      object: a mesh file (.obj, .stl, .ply, metres) to scan instead of a named object.
      object_scale: scale applied to --object (0.001 for a mesh in millimetres).
      worlds: number of scenes scanned in one batch (clutter: seeds seed, seed+1, ...).
      seed: seed of the clutter layout and of the depth noise.
      layout: clutter only: "drop" drops the objects in random orientations and simulates them
        (MuJoCo) until at rest, piles and leaning objects included (summary.json's "settle"
        says how they came to rest); "grid" stands them upright and apart.
      clutter_objects: objects per clutter world.
      trajectory: the thesis's joint poses, or six IK views 60 degrees apart around the objects.
      resolution: D435 depth mode.
      depth_unit: report depth in integer steps of this many metres, as a D435's z16 stream
        does (0.001 is RealSense's default unit; 0: exact float depth).
      renderer: depth by C MuJoCo rays (CPU) or the MJX Warp batch renderer (needs warp-lang;
        its first run compiles kernels for ~30 s, cached after); auto: Warp on a GPU.
      export_views: also write each world's views as real captures are stored, for
        `jaxzms cloud`: view_NN.png (16-bit, units of --depth-unit; float32 view_NN.npy when
        it is 0), intrinsics.json, poses.json, joints.csv (world_NNN/ for several worlds).
      out: output folder.
      params: voxel leaf and ZMS radius.
      config: the cloud construction's settings (the intrinsics come from --resolution).
    """
    from jaxzms.kernels.camera import Intrinsics
    from jaxzms.kernels.checks import at_least
    from jaxzms.sim import scan as sim_scan

    t_start = time.perf_counter()
    at_least("--depth-unit", depth_unit)
    _check_separate(export_views, out)
    from jaxzms.sim import scene_registry

    scenes = scene_registry.cli_scenes(scene, object, object_scale, worlds, seed, layout, clutter_objects)
    settle_s = time.perf_counter() - t_start
    config = dataclasses.replace(config, intrinsics=Intrinsics.d435(*map(int, resolution.split("x"))))
    views = sim_scan.render_views(scenes, config, trajectory, renderer=renderer, progress=len(scenes) > 1)
    _warn_blind(views)
    if depth_unit > 0:
        from jaxzms.io.captures import quantize_depth

        views.depth = quantize_depth(views.depth, depth_unit)
    if export_views is not None:
        _export_views(export_views, views, config, depth_unit)
    cloud, info = _scan_pipeline(views, params, config, seed)
    parameters = {"trajectory": trajectory, "renderer": sim_scan.choose_renderer(renderer),
                  "resolution": resolution, "depth_unit_m": depth_unit, "seed": seed,
                  "object": None if object is None else str(object.resolve()), "object_scale": object_scale}
    if scene == "clutter" and object is None:
        parameters.update(layout=layout, clutter_objects=clutter_objects)
    _write_scan(out, scenes, views, cloud, info, params, config, parameters, t_start, settle_s)
    _scan_table(scenes, views, cloud, info, resolution)
    _console().print(f"wrote {out}/ in {time.perf_counter() - t_start:.1f} s")


def _scan_pipeline(views, params: ZmsParams, config: CloudConfig, seed: int):
    """(ScanCloud, RunInfo) of rendered views; an index-range overflow names --voxel-size."""
    from jaxzms import pipeline
    from jaxzms.capacity import CapacityError

    try:
        return pipeline.run_scan_clouds(views.depth, views.poses, params.voxel_size, params.radius, config,
                                        seed=seed)
    except CapacityError as err:
        raise CapacityError(f"--voxel-size {params.voxel_size:g}: {err}" if "INDEX_RANGE" in str(err)
                            else str(err)) from None


def _check_separate(export_views: Path | None, out: Path) -> None:
    if export_views is not None:
        a, b = export_views.resolve(), out.resolve()
        if a == b or a in b.parents or b in a.parents:
            raise ValueError(f"--export-views {export_views} and --out {out} must be separate folders "
                             "(each is written whole, replacing what was there)")


def _write_scan(out: Path, scenes, views, cloud, info, params, config, parameters: dict, t_start: float,
                settle_s: float = 0.0):
    """Each world's outputs (OUT, or OUT/world_NNN/ for several worlds, then OUT/summary.json
    listing them), as one folder: all of it or none (`io.folders.staged_folder`)."""
    import contextlib

    from rich.progress import track

    from jaxzms.io.folders import staged_folder
    from jaxzms.outputs import write_scan_world, write_worlds_summary

    many = len(scenes) > 1
    with staged_folder(out) if many else contextlib.nullcontext(out) as folder:
        for w in track(range(len(scenes)), description="writing", console=_console(), disable=not many):
            objects = [o.to_json() for o in scenes[w].objects]
            top = {"scene": scenes[w].name, "objects": objects}
            if scenes[w].settle is not None:
                top["settle"] = scenes[w].settle.to_json()
            per_view = [{"qpos": views.qpos[w][v].tolist(), "object_pixels": int(views.object_pixels[w, v])}
                        for v in range(views.depth.shape[1])]
            timings = {"scenes_all_worlds": settle_s, "render_all_worlds": views.render_s,
                       "worlds": len(scenes), "total_so_far": time.perf_counter() - t_start}
            extras = {"depth": views.depth[w], "camera_poses": views.poses[w], "qpos": views.qpos[w],
                      "object_pixels": views.object_pixels[w]}
            target = folder / f"world_{w:03d}" if many else folder
            write_scan_world(target, cloud, w, info, params, config, top=top, parameters=parameters,
                             per_view=per_view, timings=timings, extras=extras)
        if many:
            write_worlds_summary(folder, [f"world_{w:03d}" for w in range(len(scenes))],
                                 {"scenes": [s.name for s in scenes]})


def _export_views(folder: Path, views, config, depth_unit: float) -> None:
    """Write rendered views as a real capture would be stored (what `jaxzms cloud` reads), as one
    folder: all of it or none (`io.folders.staged_folder`)."""
    from jaxzms.io import captures
    from jaxzms.io.atomic import atomic_open
    from jaxzms.io.folders import staged_folder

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
            with atomic_open(target / "joints.csv", "w") as f:
                f.write("shoulder_pan,shoulder_lift,elbow,wrist_1,wrist_2,wrist_3\n")
                for q in qpos:
                    f.write(",".join(f"{x:.17g}" for x in q) + "\n")


def sweep(
    scenes: tuple[str, ...] = ("soda_can", "bowl", "mug", "two_cubes", "door_handle", "clutter"),
    voxel_sizes: tuple[float, ...] = (0.0005, 0.001, 0.002, 0.004, 0.005, 0.007),
    radii: tuple[float, ...] = (0.001, 0.002, 0.004, 0.008, 0.012, 0.016, 0.032),
    near: tuple[float, ...] = (CloudConfig.depth_min,),
    noise_px: tuple[float, ...] = (CloudConfig.noise_px,),
    seed: int = 0,
    resolution: Resolution = "640x480",
    trajectory: Literal["thesis", "look-at"] = "thesis",
    layout: Layout = "drop",
    out: Path = Path("out/sweep"),
    ray: str | None = None,
) -> None:
    """Sweep scenes x voxel sizes x radii (x near cut-off, noise) into a tidy CSV, resumably.

    Each scene is rendered once for all its (voxel size, near, noise) groups; each group builds
    its cloud and computes the ZMS of every radius in one call (sharded over the radii when
    several devices are present). On a GPU all groups share one compiled pipeline and ZMS,
    compiled while the scenes render. Finished groups are written atomically to OUT/groups/;
    rerunning the same command skips them, so an interrupted sweep (even by SIGKILL) resumes
    where it stopped. OUT/results.csv has one row per scene x parameter set; OUT/metadata.json
    the versions, device and parameters.

    Args:
      scenes: object names or "clutter" (15 objects from --seed, in --layout; its rows say
        clutter_drop or clutter_grid, names that --scenes takes too).
      voxel_sizes: voxel leaves after assembly, metres.
      radii: ZMS radii rho, metres.
      near: depth near cut-offs, metres (0.2 D435, 0.5 the thesis's Gazebo plugin).
      noise_px: stereo disparity noise levels, pixels.
      seed: clutter layout and noise seed.
      resolution: D435 depth mode.
      trajectory: capture poses.
      layout: clutter's layout: settled ("drop") or upright and apart ("grid").
      out: output folder.
      ray: run the groups as Ray tasks (pip install -e ".[ray]"): local[:N] starts a local
        cluster of N workers (default one per core), an address (host:port, auto) joins a
        running one; this process still writes every file, and a lost worker's group reruns.
    """
    from jaxzms import sweep as sw

    todo = sw.groups(scenes, voxel_sizes, near, noise_px, seed, layout=layout)
    w, h = map(int, resolution.split("x"))
    t0 = time.perf_counter()
    if ray is None:
        stats = sw.run_sweep(out, todo, radii, resolution=(w, h), trajectory=trajectory)
    else:
        from jaxzms import distributed

        distributed.driver_on_cpu()
        stats = distributed.run_sweep(out, todo, radii, ray=ray, resolution=(w, h), trajectory=trajectory)
    parts = [
        f"{name} {stats[key]:.1f} s"
        for key, name in (
            ("cluster_s", "starting Ray"),
            ("render_s", "rendering"),
            ("compile_wait_s", "waiting for compiles"),
            ("groups_s", "groups"),
            ("write_s", "writing"),
        )
        if key in stats
    ]
    _console().print(
        f"{stats['computed']} groups computed, {stats['skipped']} already done; "
        f"{stats['rows']} rows in {out}/results.csv ({time.perf_counter() - t0:.1f} s"
        + (f": {', '.join(parts)})" if parts else ")")
    )


def _grasp_table(result) -> None:
    from rich.table import Table

    table = Table(
        title=f"LoCoMo: {len(result.cloud):,} points, {result.candidates:,} candidates, "
        f"{result.feasible:,} feasible"
    )
    for col in ("rank", "type", "score", "C1", "C2", "width (mm)", "position (m)"):
        table.add_column(col, justify="right")
    for i in range(len(result.score)):
        table.add_row(
            str(i + 1),
            str(result.type[i]),
            f"{result.score[i]:.4f}",
            f"{result.contact[i, 0]:.4f}",
            f"{result.contact[i, 1]:.4f}",
            f"{result.width[i] * 1e3:.1f}",
            ",".join(f"{v:.3f}" for v in result.position[i]),
        )
    console = _console()
    console.print(table)
    if not len(result.score):
        console.print(
            "[yellow]no feasible grasp: rejected " + ", ".join(f"{k} {v}" for k, v in result.rejected.items())
        )


def _types_table() -> None:
    from rich.table import Table

    from jaxzms.grasping import registry

    table = Table(title="grasp types and rankers (jaxzms.grasping.registry)")
    for col in ("kind", "name", "what"):
        table.add_column(col)
    for row in registry.describe():
        table.add_row(*row)
    _console().print(table)


def grasp(
    cloud: Annotated[Path | None, tyro.conf.Positional] = None,
    out: Path = Path("out/grasp"),
    exhaustive: bool = False,
    type: str = "antipodal",
    ranker: str = "locomo",
    types: bool = False,
    config: GraspConfig = GraspConfig(),
) -> None:
    """Rank parallel-jaw grasps on a cloud by LoCoMo (Local Contact Moment matching).

    The cloud is voxelised, given its ZMS at rho and PCA normals; antipodal point pairs that fit
    the gripper's stroke are tried at several rotations about the closing axis, scored by
    R = C_1^0.5 C_2^0.5 (thesis eqs. 2.5-2.9) and rejected where the fingers, the palm or the
    bench collide. Writes OUT/grasps.json (poses in the cloud's frame: position, quaternion
    x y z w, width, score, C_i) and OUT/grasps.ply (the top grasps' gripper boxes, for MeshLab,
    Open3D or the viewer).

    Args:
      cloud: a cloud file (.pcd, .ply, .npy, .xyz) in base_link (z up, bench top at z =
        --bench-z), or a `jaxzms scan` output folder (its cloud.pcd).
      out: output folder.
      exhaustive: test every candidate for collision (exact feasible and rejection counts);
        by default only the best-scored are tested until top-k pass (the same grasps, faster).
      type: the grasp type (`--types` lists them).
      ranker: the ranker that orders the feasible candidates (`--types` lists them).
      types: list the registered grasp types and rankers, and stop.
      config: LoCoMo's settings.
    """
    from jaxzms import grasp as gr
    from jaxzms import io
    from jaxzms.outputs import environment, write_json

    if types:
        return _types_table()
    if cloud is None:
        raise ValueError("give a cloud file or scan folder (or --types)")
    path = cloud / "cloud.pcd" if cloud.is_dir() else cloud
    result = gr.rank_grasps(io.read_cloud(path), config, exhaustive=exhaustive, grasp_type=type,
                            ranker=ranker)
    out.mkdir(parents=True, exist_ok=True)
    doc = result.to_json(config)
    doc.update(source=str(path), environment=environment())
    write_json(out / "grasps.json", doc)
    gr.write_grasp_meshes(out / "grasps.ply", result, config.gripper)
    _grasp_table(result)
    _console().print(f"wrote {out}/grasps.json and grasps.ply in {result.timings['total_s']:.2f} s")


def _read_views(
    depth,
    intrinsics,
    poses,
    joints,
    bag,
    depth_topic,
    info_topic,
    cloud_topic,
    clouds,
    base_frame,
    depth_scale,
):
    """Views of `jaxzms cloud`'s one source: captures.DepthViews, or a list of point arrays."""
    from jaxzms.io import captures

    if sum([bool(depth), bag is not None, bool(clouds)]) != 1:
        raise ValueError("give exactly one of --depth, --bag or --clouds")
    if depth:
        if intrinsics is None:
            raise ValueError("--depth needs --intrinsics")
        from jaxzms.sim.scan import camera_poses_from_joints

        return captures.read_depth_views(
            depth,
            intrinsics,
            poses_file=poses,
            joints_file=joints,
            depth_scale=depth_scale,
            pose_from_joints=camera_poses_from_joints,
        )
    if bag is not None:
        return captures.read_bag(
            bag,
            depth_topic=depth_topic,
            info_topic=info_topic,
            cloud_topic=cloud_topic,
            base_frame=base_frame,
            depth_scale=0.001 if depth_scale is None else depth_scale,
        )
    return captures.read_point_views(clouds)


def cloud(
    depth: tuple[Path, ...] = (),
    intrinsics: Path | None = None,
    poses: Path | None = None,
    joints: Path | None = None,
    bag: Path | None = None,
    depth_topic: str | None = None,
    info_topic: str | None = None,
    cloud_topic: str | None = None,
    clouds: tuple[Path, ...] = (),
    base_frame: str = "base_link",
    depth_scale: float | None = None,
    out: Path = Path("out/cloud"),
    params: ZmsParams = ZmsParams(),
    config: CloudConfig = CloudConfig(),
) -> None:
    """Assemble real captures into a cloud with its ZMS: the same stages and outputs as `scan`.

    Three sources (give one):
      depth images: --depth v1.png v2.png ... --intrinsics K.json and --poses poses.json (one
        camera_depth_optical_frame -> base_link 4x4 per view) or --joints joints.csv (UR5
        angles per view, posed by the workcell's kinematics);
      a ROS 1 / ROS 2 bag (RealSense Viewer .bag too): --bag FILE with --depth-topic and
        --info-topic (sensor_msgs/Image + CameraInfo), or --cloud-topic (PointCloud2); poses
        from /tf and /tf_static at each message's stamp;
      clouds already in base_link: --clouds a.pcd b.ply ...

    Then: z crop, 0.5 mm voxel grid per view, assembly, x crop, voxel grid, ZMS; writes
    cloud.pcd, zms_array.txt, zm_cloud.pcd, results.npz and summary.json into OUT.

    Args:
      depth: depth images (16-bit PNG/TIFF in units of --depth-scale, or float32 .npy/.tiff metres).
      intrinsics: JSON with fx, fy, cx, cy, width, height[, depth_scale] (or RealSense's ppx/ppy layout).
      poses: JSON or CSV of camera -> base poses, one per depth image.
      joints: CSV or JSON of UR5 joint angles, one row per depth image (instead of --poses).
      bag: a ROS 1 .bag or ROS 2 bag folder / .db3 / .mcap.
      depth_topic: sensor_msgs/Image topic in the bag.
      info_topic: sensor_msgs/CameraInfo topic in the bag.
      cloud_topic: sensor_msgs/PointCloud2 topic in the bag (instead of depth images).
      clouds: point cloud files already in the base frame, one per view.
      base_frame: the tf frame the cloud is assembled in.
      depth_scale: metres per unit of integer depth (overrides the intrinsics file; bags: default 0.001).
      out: output folder.
      params: voxel leaf and ZMS radius.
      config: the cloud construction's settings (the intrinsics come from the capture).
    """
    from jaxzms.capacity import CapacityError
    from jaxzms.outputs import write_scan_world

    t0 = time.perf_counter()
    views = _read_views(depth, intrinsics, poses, joints, bag, depth_topic, info_topic, cloud_topic, clouds,
                        base_frame, depth_scale)
    read_s = time.perf_counter() - t0
    try:
        res, info, config, kind, extras = _cloud_of_views(views, params, config)
    except CapacityError as err:
        raise CapacityError(f"--voxel-size {params.voxel_size:g}: {err}" if "INDEX_RANGE" in str(err)
                            else str(err)) from None
    sources = (getattr(views, "sources", None) or [str(c) for c in clouds]
               or [f"{bag}:{cloud_topic}"] * len(views))
    if depth and depth_scale is None:  # the scale the images were read with, for summary.json
        from jaxzms.io.captures import read_intrinsics

        depth_scale = read_intrinsics(intrinsics)[1]
    elif bag is not None and depth_scale is None:
        depth_scale = 0.001
    rows = None if kind == "depth" else sum(len(v) for v in views)
    write_scan_world(out, res, 0, info, params, config, top={"source": kind},
                     parameters={"base_frame": base_frame, "depth_scale": depth_scale},
                     per_view=[{"from": s} for s in sources], timings={"read": read_s}, extras=extras,
                     input_rows=rows)
    _console().print(f"{len(sources)} views -> {int(res.count[0]):,} points at {params.voxel_size * 1e3:g} "
                     f"mm, ZMS at rho {params.radius * 1e3:g} mm: wrote {out}/ in "
                     f"{time.perf_counter() - t0:.1f} s")


def _cloud_of_views(views, params: ZmsParams, config: CloudConfig):
    """(ScanCloud, RunInfo, the config used, source kind, extra npz arrays) of captured views."""
    from jaxzms import pipeline
    from jaxzms.io import captures

    if isinstance(views, captures.DepthViews):
        config = dataclasses.replace(config, intrinsics=views.intrinsics)
        res, info = pipeline.run_scan_clouds(views.depth[None], views.poses[None], params.voxel_size,
                                             params.radius, config)
        return res, info, config, "depth", {"depth": views.depth, "camera_poses": views.poses}
    pts, valid = captures.pad_views(views)
    res, info = pipeline.run_point_views(pts[None], valid[None], params.voxel_size, params.radius, config)
    return res, info, config, "points", {}


def _scan_source(scene: str, radius: float, layout: str = "drop"):
    """A viewer source from a fresh scan of `scene` (1 mm leaf)."""
    from jaxzms import pipeline, viewer
    from jaxzms.sim import scan as sim_scan
    from jaxzms.sim import scene_registry

    config = pipeline.CloudConfig()
    views = sim_scan.render_views([scene_registry.named_scene(scene, layout=layout)], config)
    res, _ = pipeline.run_scan_clouds(views.depth, views.poses, ZmsParams.voxel_size, radius, config)
    n = int(res.count[0])
    return viewer.Source(
        res.points[0][:n],
        name=scene,
        camera_poses=views.poses[0],
        qpos=views.qpos,
        intrinsics=(config.intrinsics.width, config.intrinsics.height),
    )


def view(
    cloud: Annotated[Path | None, tyro.conf.Positional] = None,
    scene: str | None = None,
    layout: Layout = "drop",
    grasps: Path | None = None,
    radius: float = ZmsParams.radius,
    voxel_size: float = 0.0,
    host: str = "127.0.0.1",
    port: int = 8080,
    export_dir: Path = Path("out/view"),
) -> None:
    """Open the browser viewer: cloud, ZM points, ZMS vectors coloured by |n_rho|, live.

    Shows a cloud file (.pcd, .ply, .npy, .xyz), a `jaxzms scan` / `jaxzms cloud` output folder
    (with the robot at each scan pose and the camera frustums), or a fresh scan of --scene; a
    `jaxzms trial` output folder is replayed (trial selector, time slider, play/pause).
    Sliders recompute the voxel grid and the ZMS through the jitted kernels; click a point (or
    type its index) to see its ball, the point in red and its ZM; the export button writes what
    is shown into --export-dir. Prints the URL; a busy port moves to the next free one. Ctrl-C
    stops it.

    Args:
      cloud: a cloud file or a scan output folder.
      scene: scan this scene first (soda_can, bowl, mug, clutter, ...) instead of a file.
      layout: --scene clutter's layout: settled ("drop") or upright and apart ("grid").
      grasps: a `jaxzms grasp` grasps.json whose grasps are drawn as gripper boxes.
      radius: initial ZMS radius rho, metres.
      voxel_size: initial voxel leaf, metres (0: the cloud as given).
      host: interface to serve on (0.0.0.0 to reach it from another machine).
      port: port to try first.
      export_dir: where the export button writes.
    """
    from jaxzms import viewer

    if (cloud is None) == (scene is None):
        raise ValueError("give a cloud file / scan folder, or --scene NAME")
    if scene is None and viewer.is_trial_folder(cloud):  # a `jaxzms trial` folder: replay it
        app = viewer.ReplayApp(viewer.load_replay(cloud), host_name=host, port=port)
        shown = f"{len(app.replay.rows)} trials"
    else:
        src = _scan_source(scene, radius, layout) if scene is not None else viewer.load_source(cloud)
        if grasps is not None:
            from jaxzms.grasp import load_grasps

            src.grasps, src.gripper = load_grasps(grasps)
        app = viewer.ViewerApp(
            src, radius=radius, voxel_size=voxel_size, host_name=host, port=port, export_dir=export_dir
        )
        shown = f"{len(app.cloud):,} points"
    console = _console()
    if app.port != port:
        console.print(f"[yellow]port {port} is busy: serving on {app.port} instead")
    console.print(f"jaxzms view: open {app.url()}  ({shown}; Ctrl-C to stop)")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        app.stop()


def _trial_scene_and_cloud(scan_dir: Path | None, scene: str, object: Path | None, object_scale: float,
                           layout: str = "drop"):
    """(scene, cloud, its source): read from a `jaxzms scan` folder, or scanned here with the
    scan's defaults."""
    import json

    from jaxzms import io
    from jaxzms.io.folders import check_complete
    from jaxzms.sim import scene_registry

    if scan_dir is not None:
        summary = json.loads((check_complete(scan_dir) / "summary.json").read_text())
        return scene_registry.scene_of_scan(summary), io.read_cloud(scan_dir), str(scan_dir)
    from jaxzms.sim import scan as sim_scan

    sc = scene_registry.cli_scenes(scene, object, object_scale, 1, 0, layout)[0]
    views, cloud = sim_scan.scan_cloud(sc)
    _warn_blind(views)
    return sc, cloud, f"scanned {sc.name}"


def _trial_table(summary: dict, out: Path) -> None:
    from rich.table import Table

    table = Table(title=f"grasp trials: {summary['trials']} trials of {summary['grasps']} LoCoMo grasps "
                        f"({summary['backend']}, {summary['trials_per_min']:,.0f} trials/min)")
    for col in ("rank", "success rate", "trials"):
        table.add_column(col, justify="right")
    for r, rate in enumerate(summary["per_rank_success"]):
        table.add_row(str(r + 1), f"{rate:.2f}", str(summary["trials_per_grasp"]))
    console = _console()
    console.print(table)
    failures = ", ".join(f"{k} {v}" for k, v in summary["failures"].items() if k != "none")
    console.print(f"success@1 {summary['success_at_1']:.2f}, success@{summary['k']} "
                  f"{summary['success_at_k']:.2f}; failures: {failures}")
    console.print(f"wrote {out}/: trials.csv summary.json trials.png trajectories.npz grasps.json")


def trial(
    scan_dir: Annotated[Path | None, tyro.conf.Positional] = None,
    scene: str = "soda_can",
    layout: Layout = "drop",
    object: Path | None = None,
    object_scale: float = 1.0,
    top_k: int = GraspConfig.top_k,
    gripper: Annotated[Gripper, GRIPPER_BY_NAME] = GraspConfig.gripper,
    grip_force: float = GripperPhysics.grip_force,
    friction: float = GripperPhysics.pad_friction,
    trials_per_grasp: int = 1,
    seed: int = 0,
    backend: Literal["mujoco", "mjx", "mjx-warp"] = "mujoco",
    type: str = "antipodal",
    ranker: str = "locomo",
    out: Path = Path("out/trial"),
) -> None:
    """Execute the best LoCoMo grasps in MuJoCo on the scanned objects: each holds or fails.

    The grasps are planned on the sensed cloud and executed on the true objects of the same
    scene: open at a pre-grasp pose 10 cm back along the approach, move in, close with the
    force limit, lift 20 cm, shake +-5 cm along x and y; success = the object still between
    the pads and >= 10 cm up. Failures: collision (on the approach), empty (nothing between the
    pads), slip (lost in the lift), drop (lost in the shake). Writes OUT/trials.csv (one row
    per trial), summary.json (success@1, success@k, failures), trials.png, trajectories.npz (for
    replay) and grasps.json.

    Args:
      scan_dir: a `jaxzms scan` output folder (its scene is read from summary.json); without
        it --scene (or --object) is scanned first, with the scan's defaults.
      scene: an object name or "clutter" to scan when no SCAN_DIR is given.
      layout: --scene clutter's layout: settled ("drop", what is scanned is grasped in the same
        settled poses) or upright and apart ("grid").
      object: a mesh file (.obj, .stl, .ply, metres) to scan and grasp instead of --scene.
      object_scale: scale applied to --object (0.001 for a mesh in millimetres).
      top_k: LoCoMo grasps tried, best first.
      gripper: Robotiq preset (the ranking and the physics use the same one).
      grip_force: finger force limit, N (a 2F-85 gives 20-235 N).
      friction: Coulomb friction of the pads (silicone on dry objects: 0.8-1.2).
      trials_per_grasp: trials per grasp; trial 0 at the planned pose, the rest with seeded
        +-2 mm / 2 degree pose noise.
      seed: seed of the pose noise.
      backend: C MuJoCo (rollout on every core), MJX (one jitted, vmapped call; for GPUs) or
        MJX through MuJoCo Warp (mjx-warp: GPUs; needs warp-lang).
      type: the grasp type (`jaxzms grasp --types` lists them).
      ranker: the ranker of the feasible candidates (locomo, random, ...).
      out: output folder.
    """
    from jaxzms import grasp as gr
    from jaxzms import grasp_trials as tr
    from jaxzms.io.folders import staged_folder
    from jaxzms.kernels.checks import capacity
    from jaxzms.outputs import write_json
    from jaxzms.sim.execution import TrialConfig

    t0 = time.perf_counter()
    capacity("--trials-per-grasp", trials_per_grasp)
    grasp_config = dataclasses.replace(GraspConfig(), gripper=gripper, top_k=top_k)
    physics = dataclasses.replace(GripperPhysics(), grip_force=grip_force, pad_friction=friction)
    config = TrialConfig(gripper=gripper, physics=physics)
    sc, cloud, source = _trial_scene_and_cloud(scan_dir, scene, object, object_scale, layout)
    grasps = gr.rank_grasps(cloud, grasp_config, grasp_type=type, ranker=ranker)
    if not len(grasps.score):
        raise ValueError(f"{type} found no feasible grasp on {source} (rejected: {grasps.rejected})")
    results = tr.run_grasp_trials(sc, grasps, config, backend=backend, trials_per_grasp=trials_per_grasp,
                                  seed=seed)
    doc = grasps.to_json(grasp_config)
    extra = {"scene": sc.name, "source": source, "grasp_config": doc["config"],
             "seconds": time.perf_counter() - t0}
    with staged_folder(out) as staging:
        write_json(staging / "grasps.json", doc)
        paths = tr.write_trials(staging, results, grasps, extra, config=config, scene=sc)
    _trial_table(paths["summary"], out)


def trial_sweep(
    scenes: tuple[str, ...] = ("soda_can", "cube", "mug"),
    voxel_sizes: tuple[float, ...] = (0.002, 0.004, 0.006),
    radii: tuple[float, ...] = (0.008, 0.016, 0.024),
    top_k: int = 5,
    trials_per_grasp: int = 2,
    seed: int = 0,
    layout: Layout = "drop",
    out: Path = Path("out/trial_sweep"),
    ray: str | None = None,
) -> None:
    """Sweep LoCoMo's voxel size x rho judged by outcome: grasp success in physics, resumably.

    Each scene is scanned once; for every (voxel size, rho) its top-k LoCoMo grasps are executed
    in MuJoCo (the `jaxzms trial` protocol, C rollout). Finished groups are written atomically
    to OUT/groups/; rerunning the same command skips them (even after SIGKILL). OUT/results.csv
    has one row per scene x voxel size x rho: feasible candidates, success@1, success@k, failures
    by mode, mean LoCoMo score, seconds.

    Args:
      scenes: object names or "clutter" (rows say clutter_drop or clutter_grid).
      voxel_sizes: LoCoMo's voxel leaves, metres.
      radii: LoCoMo's ZMS radii rho, metres.
      top_k: grasps tried per group, best first.
      trials_per_grasp: trials per grasp (trial 0 nominal, the rest with seeded pose noise).
      seed: seed of the pose noise.
      layout: clutter's layout: settled ("drop") or upright and apart ("grid").
      out: output folder.
      ray: run the groups as Ray tasks split by scene across workers (pip install -e ".[ray]"):
        local[:N] starts a local cluster of N workers, or a running cluster's address (host:port,
        or auto), as `jaxzms sweep --ray`.
    """
    from jaxzms import outcome_sweep as ts

    t0 = time.perf_counter()
    stats = ts.sweep_trials(out, ts.trial_groups(scenes, voxel_sizes, radii, layout=layout), top_k=top_k,
                            trials_per_grasp=trials_per_grasp, seed=seed, ray=ray)
    _console().print(f"{stats['computed']} groups computed, {stats['skipped']} already done; {stats['rows']} "
                     f"rows in {out}/results.csv ({time.perf_counter() - t0:.1f} s)")


def _clear_table(summary: dict, out: Path) -> None:
    from rich.table import Table

    table = Table(title=f"clearing {summary['scene']}: {summary['cleared']} of {summary['objects']} objects "
                        f"cleared in {summary['attempts']} attempts")
    for col in ("attempt", "objects", "target", "outcome", "cleared", "lost"):
        table.add_column(col)
    for a in summary["attempt_rows"]:
        table.add_row(str(a["attempt"] + 1), str(a["objects_before"]), a["target"] or "-",
                      "held" if a["success"] else a["failure"], a["cleared"] or "-", a["lost"] or "-")
    console = _console()
    console.print(table)
    per, share = summary["attempts_per_cleared"], summary["cleared_fraction"] or 0.0
    console.print(f"cleared {share:.0%} of the objects, "
                  f"{'-' if per is None else f'{per:.2f}'} attempts per cleared object; "
                  f"wrote {out}/: attempts.csv clearing.png summary.json")


def clear(
    scene: str = "clutter",
    layout: Layout = "drop",
    clutter_objects: int = 8,
    seed: int = 0,
    gripper: Annotated[Gripper, GRIPPER_BY_NAME] = GraspConfig.gripper,
    grip_force: float = GripperPhysics.grip_force,
    friction: float = GripperPhysics.pad_friction,
    max_failures: int = 3,
    out: Path = Path("out/clear"),
) -> None:
    """Clear a bench: scan, execute the best LoCoMo grasp, take away what was lifted, rescan.

    Every attempt is one grasp trial (the `jaxzms trial` protocol, C MuJoCo) in the world that
    was scanned, with every object free: a grasp may push or topple its neighbours, and the
    next scan sees the world the physics left, settled again. Stops when the bench is empty,
    after --max-failures failed attempts in a row, or when no feasible grasp is found. Writes
    OUT/attempts.csv (one row per attempt), clearing.png and summary.json (objects cleared,
    attempts per cleared object, failures by mode).

    Args:
      scene: "clutter" (a pile of --clutter-objects) or an object name.
      layout: clutter dropped and settled ("drop") or upright and apart ("grid").
      clutter_objects: objects in the clutter.
      seed: the clutter's seed.
      gripper: Robotiq preset (the ranking and the physics use the same one).
      grip_force: finger force limit, N (a 2F-85 gives 20-235 N).
      friction: Coulomb friction of the pads.
      max_failures: failed attempts in a row that end the run.
      out: output folder.
    """
    from jaxzms import clearing
    from jaxzms.kernels.checks import capacity

    t0 = time.perf_counter()
    capacity("--max-failures", max_failures)
    from jaxzms.sim import scene_registry

    sc = scene_registry.cli_scenes(scene, None, 1.0, 1, seed, layout, clutter_objects)[0]
    physics = dataclasses.replace(GripperPhysics(), grip_force=grip_force, pad_friction=friction)
    config = clearing.ClearingConfig(max_failures=max_failures).with_gripper(gripper, physics)
    run = clearing.clear_bench(sc, config, progress=True)
    clearing.write_clearing(out, run, sc, {"seconds": time.perf_counter() - t0})
    import json

    _clear_table(json.loads((out / "summary.json").read_text()), out)


SUBCOMMANDS = {
    "scan": scan,
    "cloud": cloud,
    "sweep": sweep,
    "grasp": grasp,
    "trial": trial,
    "trial-sweep": trial_sweep,
    "clear": clear,
    "view": view,
    "demo": demo,
    "zms": zms,
    "voxel": voxel,
}


CACHE_ENV = "JAXZMS_COMPILE_CACHE"
"""Folder of JAX's persistent compilation cache for the CLI (default ~/.cache/jaxzms/xla;
`off` disables it): a rerun with the same shapes loads its compiled kernels instead of
compiling them again."""

TRACEBACK_ENV = "JAXZMS_TRACEBACK"
"""Set to 1 to see the full traceback of an error the CLI would print as one line."""


def _compile_cache() -> None:
    import jax

    folder = os.environ.get(CACHE_ENV, str(Path.home() / ".cache" / "jaxzms" / "xla"))
    if folder.lower() == "off" or jax.config.jax_compilation_cache_dir:
        return  # off, or the user set JAX's own cache folder
    jax.config.update("jax_compilation_cache_dir", folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


def main(args: list[str] | None = None) -> None:
    """Entry point of the `jaxzms` command: errors of the library become one line and exit 1."""
    from jaxzms.capacity import CapacityError

    argv = sys.argv[1:] if args is None else list(args)
    name = next((a for a in argv if a in SUBCOMMANDS), "")
    _compile_cache()
    try:
        tyro.extras.subcommand_cli_from_dict(
            SUBCOMMANDS,
            description="jaxzms: point clouds and Zero Moment Shift (ZMS) in JAX. Pick a subcommand.",
            args=argv,
            config=(tyro.conf.OmitArgPrefixes,),
        )
    except (OSError, ValueError, KeyError, CapacityError) as err:
        if os.environ.get(TRACEBACK_ENV) == "1":
            raise
        message = err.args[0] if isinstance(err, KeyError) and err.args else err
        raise SystemExit(f"jaxzms {name}: {message}".replace("  ", " ")) from None


if __name__ == "__main__":
    main()
