"""The `jaxzms` command line: one subcommand per job (`jaxzms --help` lists them)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import tyro


def _console():
    from rich.console import Console

    return Console(stderr=True)


def _process(cloud: np.ndarray, voxel_size: float, radius: float, out: Path, params: dict,
             demo_index: int | None, timings: dict) -> dict:
    """Voxelise (if voxel_size > 0), compute exact ZMS, write outputs, return the summary."""
    from jaxzms import host
    from jaxzms.kernels._checks import at_least
    from jaxzms.outputs import write_zms_outputs

    stages = {"input": int(len(cloud))}
    t0 = time.perf_counter()
    try:
        at_least("--voxel-size (0: no voxel grid)", voxel_size)
        if voxel_size > 0:
            cloud = host.voxel(cloud, voxel_size)
        stages["voxel"] = int(len(cloud))
        t1 = time.perf_counter()
        report = host.zms(cloud, radius)
    except ValueError as err:
        raise SystemExit(f"jaxzms: {err}") from None
    t2 = time.perf_counter()
    timings.update(voxel_s=t1 - t0, zms_s=t2 - t1)
    if demo_index is not None and not 0 <= demo_index < len(cloud):
        raise SystemExit(f"--demo-index must be in [0, {len(cloud)}), got {demo_index}")
    summary = {"parameters": params, "points_after_stage": stages,
               "timings_s_first_call_includes_compile": timings}
    write_zms_outputs(out, cloud, report, summary, demo_index=demo_index)
    return {"points": len(cloud), "report": report}


def _print_result(out: Path, result: dict, timings: dict) -> None:
    from rich.table import Table

    report = result["report"]
    norm = report.norm
    table = Table(title=f"ZMS at rho = {report.radius * 1e3:g} mm")
    for col in ("points", "mean ball", "mean |n_rho| (mm)", "max |n_rho| (mm)", "max_nn", "time (s)"):
        table.add_column(col, justify="right")
    table.add_row(
        f"{result['points']:,}",
        f"{report.count.mean():.1f}" if result["points"] else "-",
        f"{norm.mean() * 1e3:.4f}" if result["points"] else "-",
        f"{norm.max(initial=0) * 1e3:.4f}",
        str(report.max_nn),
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
    try:
        points = io.read_cloud(cloud)
    except (OSError, ValueError) as err:
        raise SystemExit(f"jaxzms zms: {err}") from None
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

    try:
        points = io.read_cloud(cloud)
        down = host.voxel(points, voxel_size)
        io.write_cloud(out, down)
    except (OSError, ValueError) as err:
        raise SystemExit(f"jaxzms voxel: {err}") from None
    _console().print(f"{len(points):,} points -> {len(down):,} voxels at {voxel_size * 1e3:g} mm: {out}")


def scan(
    scene: str = "soda_can",
    object: Path | None = None,
    object_scale: float = 1.0,
    worlds: int = 1,
    seed: int = 0,
    trajectory: Literal["thesis", "look-at"] = "thesis",
    resolution: Literal["1280x720", "848x480", "640x480", "424x240"] = "640x480",
    voxel_size: float = 0.001,
    radius: float = 0.008,
    near: float = 0.2,
    noise_px: float = 0.0,
    depth_unit: float = 0.0,
    renderer: Literal["auto", "mujoco", "warp"] = "auto",
    export_views: Path | None = None,
    out: Path = Path("out/scan"),
) -> None:
    """Scan a simulated workcell scene: six depth views, assembled cloud, voxel grid, ZMS.

    The UR5 moves through the thesis's poses (or a look-at trajectory), the wrist D435 takes a
    depth image at each, and the views are deprojected, cropped, voxelised, assembled in
    base_link, voxelised again and given their ZMS, all in one jitted function batched over
    worlds. Writes cloud.pcd, zms_array.txt, zm_cloud.pcd, results.npz and summary.json into
    OUT (OUT/world_NNN/ for several worlds).

    Args:
      scene: an object name (soda_can, bowl, cube, two_cubes, mug, door_handle, gear, disk,
        drill) for one object at world (0.4, 0, 1), or "clutter" for 15 random objects.
      object: a mesh file (.obj, .stl, .ply, metres) to scan instead of a named object.
      object_scale: scale applied to --object (0.001 for a mesh in millimetres).
      worlds: number of scenes scanned in one batch (clutter: seeds seed, seed+1, ...).
      seed: seed of the clutter layout and of the depth noise.
      trajectory: the thesis's joint poses, or six IK views 60 degrees apart around the objects.
      resolution: D435 depth mode.
      voxel_size: voxel leaf after assembly, metres (the thesis: 0.5-7 mm, default 1 mm).
      radius: ZMS ball radius rho, metres.
      near: depth near cut-off, metres (D435: 0.2; the thesis's Gazebo plugin: 0.5).
      noise_px: stereo disparity noise in pixels (0: noise-free; about 0.08 for a D435).
      depth_unit: report depth in integer steps of this many metres, as a D435's z16 stream
        does (0.001 is RealSense's default unit; 0: exact float depth).
      export_views: also write each world's views as real captures are stored, for
        `jaxzms cloud`: view_NN.png (16-bit, units of --depth-unit; float32 view_NN.npy when
        it is 0), intrinsics.json, poses.json, joints.csv (world_NNN/ for several worlds).
      renderer: depth by C MuJoCo rays (CPU) or the MJX Warp batch renderer (needs warp-lang;
        its first run compiles kernels for ~30 s, cached after); auto: Warp on a GPU.
      out: output folder.
    """
    from rich.progress import track

    from jaxzms import pipeline
    from jaxzms.host import ZmsReport
    from jaxzms.kernels._checks import at_least, capacity
    from jaxzms.kernels.camera import Intrinsics
    from jaxzms.outputs import write_zms_outputs
    from jaxzms.sim import scan as sim_scan
    from jaxzms.sim import scene as scn

    t_start = time.perf_counter()
    try:
        capacity("--worlds", worlds)
        for name, value, strict in (("--voxel-size", voxel_size, True), ("--radius", radius, True),
                                    ("--object-scale", object_scale, True), ("--depth-unit", depth_unit, False)):
            at_least(name, value, strict=strict)
    except ValueError as err:
        raise SystemExit(f"jaxzms scan: {err}") from None
    try:
        if object is not None:
            scenes = [scn.single(object.stem, mesh_file=scn.user_object(object, scale=object_scale))] * worlds
        elif scene == "clutter":
            scenes = [scn.clutter(15, seed + w) for w in range(worlds)]
        else:
            scenes = [scn.single(scene)] * worlds
    except (OSError, ValueError) as err:
        raise SystemExit(f"jaxzms scan: {err}") from None
    width, height = map(int, resolution.split("x"))
    try:
        config = pipeline.CloudConfig(intrinsics=Intrinsics.d435(width, height), depth_min=near, noise_px=noise_px)
        views = sim_scan.render_views(scenes, config, trajectory, renderer=renderer, progress=len(scenes) > 1)
    except ValueError as err:
        raise SystemExit(f"jaxzms scan: {err}") from None
    blind = [(w, v) for w in range(len(scenes)) for v in range(views.depth.shape[1])
             if views.object_pixels[w, v] < sim_scan.MIN_OBJECT_PIXELS]
    console = _console()
    for w, v in blind:
        console.print(f"[yellow]warning: world {w} view {v + 1} sees only {views.object_pixels[w, v]} object pixels")
    if depth_unit < 0:
        raise SystemExit("jaxzms scan: --depth-unit must be >= 0")
    if depth_unit > 0:
        from jaxzms.io.captures import quantize_depth

        views.depth = quantize_depth(views.depth, depth_unit)
    if export_views is not None:
        _export_views(export_views, views, config, depth_unit)
    cloud, caps = pipeline.run_scan_clouds(views.depth, views.poses, voxel_size, radius, config, seed=seed)
    for w in track(range(len(scenes)), description="writing", console=console, disable=len(scenes) == 1):
        n = int(cloud.count[w])
        pts = cloud.points[w][:n]
        report = ZmsReport(cloud.zms.shift[w][:n], cloud.zms.moment[w][:n], cloud.zms.count[w][:n],
                           np.ones(n, bool), radius, caps["max_nn"], caps["attempts"])
        vc = cloud.view_counts[w]
        summary = {
            "scene": scenes[w].name,
            "objects": [{"name": o.name, "xy_world_m": o.xy, "yaw_rad": o.yaw} for o in scenes[w].objects],
            "parameters": {"trajectory": trajectory, "renderer": sim_scan.choose_renderer(renderer), "resolution": resolution, "voxel_size_m": voxel_size,
                           "view_voxel_m": config.view_voxel, "radius_m": radius, "near_m": near,
                           "far_m": config.depth_max, "noise_px": noise_px, "depth_unit_m": depth_unit, "seed": seed,
                           "z_crop_m": config.z_crop, "x_crop_m": config.x_crop},
            "per_view": [{"view": v + 1, "qpos": views.qpos[w][v].tolist(), "depth_points": int(vc[0, v]),
                          "after_z_crop": int(vc[1, v]), "after_view_voxel": int(vc[2, v]),
                          "after_x_crop": int(vc[3, v]), "object_pixels": int(views.object_pixels[w, v])}
                         for v in range(vc.shape[1])],
            "points_after_stage": {"depth": int(vc[0].sum()), "z_crop": int(vc[1].sum()),
                                   "view_voxel": int(vc[2].sum()), "assembled": int(cloud.stage_counts[w][0]),
                                   "x_crop": int(cloud.stage_counts[w][1]), "voxel": n},
            "capacities": {"max_points": caps["max_points"], "max_nn": caps["max_nn"]},
            "timings_s": {"render_all_worlds": views.render_s, "compile": caps["compile_s"],
                          "pipeline_all_worlds": caps["run_s"], "worlds": len(scenes),
                          "total_so_far": time.perf_counter() - t_start},
        }
        target = out if len(scenes) == 1 else out / f"world_{w:03d}"
        extras = {"depth": views.depth[w], "camera_poses": views.poses[w], "qpos": views.qpos[w],
                  "view_counts": vc, "object_pixels": views.object_pixels[w]}
        write_zms_outputs(target, pts, report, summary, extra_arrays=extras)
    from rich.table import Table

    table = Table(title=f"scan: {len(scenes)} world(s) x {views.depth.shape[1]} views at {resolution}")
    for col in ("world", "scene", "points", "mean |n_rho| (mm)", "render (s)", "compile (s)", "pipeline (s)"):
        table.add_column(col, justify="right")
    for w in range(min(len(scenes), 8)):
        n = int(cloud.count[w])
        norm = np.linalg.norm(cloud.zms.shift[w][:n], axis=1)
        table.add_row(str(w), scenes[w].name, f"{n:,}", f"{norm.mean() * 1e3:.4f}" if n else "-",
                      f"{views.render_s:.2f}", f"{caps['compile_s']:.2f}", f"{caps['run_s']:.2f}")
    console.print(table)
    console.print(f"wrote {out}/ in {time.perf_counter() - t_start:.1f} s")


def _export_views(folder: Path, views, config, depth_unit: float) -> None:
    """Write rendered views as a real capture would be stored (what `jaxzms cloud` reads)."""
    from jaxzms.io import captures
    from jaxzms.io._atomic import atomic_open

    for w in range(views.depth.shape[0]):
        target = folder if views.depth.shape[0] == 1 else folder / f"world_{w:03d}"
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
    near: tuple[float, ...] = (0.2,),
    noise_px: tuple[float, ...] = (0.0,),
    seed: int = 0,
    resolution: Literal["1280x720", "848x480", "640x480", "424x240"] = "640x480",
    trajectory: Literal["thesis", "look-at"] = "thesis",
    out: Path = Path("out/sweep"),
) -> None:
    """Sweep scenes x voxel sizes x radii (x near cut-off, noise) into a tidy CSV, resumably.

    Each scene is rendered once for all its (voxel size, near, noise) groups; each group builds
    its cloud and computes the ZMS of every radius in one call (sharded over the radii when
    several devices are present). On a GPU all groups share one compiled pipeline and ZMS,
    compiled while the scenes render. Finished groups are written atomically to OUT/groups/; rerunning the same command
    skips them, so an interrupted sweep (even by SIGKILL) resumes where it stopped.
    OUT/results.csv has one row per scene x parameter set; OUT/metadata.json the versions,
    device and parameters.

    Args:
      scenes: object names or "clutter" (15 objects, layout from --seed).
      voxel_sizes: voxel leaves after assembly, metres.
      radii: ZMS radii rho, metres.
      near: depth near cut-offs, metres (0.2 D435, 0.5 the thesis's Gazebo plugin).
      noise_px: stereo disparity noise levels, pixels.
      seed: clutter layout and noise seed.
      resolution: D435 depth mode.
      trajectory: capture poses.
      out: output folder.
    """
    from jaxzms import sweep as sw

    todo = sw.groups(scenes, voxel_sizes, near, noise_px, seed)
    w, h = map(int, resolution.split("x"))
    t0 = time.perf_counter()
    try:
        stats = sw.run_sweep(out, todo, radii, resolution=(w, h), trajectory=trajectory)
    except ValueError as err:
        raise SystemExit(f"jaxzms sweep: {err}") from None
    parts = [f"{name} {stats[key]:.1f} s" for key, name in
             (("render_s", "rendering"), ("compile_wait_s", "waiting for compiles"), ("groups_s", "groups"),
              ("write_s", "writing")) if key in stats]
    _console().print(f"{stats['computed']} groups computed, {stats['skipped']} already done; "
                     f"{stats['rows']} rows in {out}/results.csv ({time.perf_counter() - t0:.1f} s"
                     + (f": {', '.join(parts)})" if parts else ")"))


def grasp(
    cloud: Annotated[Path, tyro.conf.Positional],
    out: Path = Path("out/grasp"),
    gripper: Literal["2f85", "2f140"] = "2f85",
    voxel_size: float = 0.004,
    radius: float = 0.016,
    top_k: int = 10,
    friction: float = 0.3,
    anchors: int = 256,
    rotations: int = 10,
    max_tilt_deg: float = 60.0,
    bench_z: float = 0.0,
    centroid_sigma: float | None = None,
    min_separation: float = 0.01,
    exhaustive: bool = False,
    seed: int = 0,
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
      gripper: Robotiq 2F-85 (85 mm stroke) or 2F-140 preset.
      voxel_size: voxel leaf applied first, metres (0: use the cloud as it is).
      radius: ZMS radius rho, metres (the LoCoMo authors used 4 x their voxel).
      top_k: grasps written.
      friction: friction coefficient of the antipodal test (cone half angle atan(mu)).
      anchors: anchor points drawn per scene (each with its 2 most antipodal partners).
      rotations: approach directions per point pair, spread over +-max_tilt_deg.
      max_tilt_deg: largest approach angle from straight down.
      bench_z: bench top height in the cloud's frame.
      centroid_sigma: prefer grasps near the cloud's centroid with this length scale, metres
        (the thesis's proposal for single homogeneous objects); off when not given.
      min_separation: drop a grasp whose centre lies this close to a better one with nearly the
        same closing axis and approach (20 degrees), metres; 0 keeps the exact ranking.
      exhaustive: test every candidate for collision (exact feasible and rejection counts);
        by default only the best-scored are tested until top-k pass (the same grasps, faster).
      seed: anchor sampling seed.
    """
    from jaxzms import grasp as gr
    from jaxzms import io
    from jaxzms.gripper import PRESETS
    from jaxzms.outputs import environment, write_json

    path = cloud / "cloud.pcd" if cloud.is_dir() else cloud
    try:
        points = io.read_cloud(path)
        config = gr.GraspConfig(
            gripper=PRESETS[gripper], radius=radius, voxel_size=voxel_size or None,
            num_anchors=anchors, rotations=rotations, friction=friction, max_tilt_deg=max_tilt_deg,
            bench_z=bench_z, centroid_sigma=centroid_sigma, seed=seed)
        result = gr.rank_grasps(points, config, top_k=top_k, min_separation=min_separation,
                                exhaustive=exhaustive)
    except (OSError, ValueError) as err:
        raise SystemExit(f"jaxzms grasp: {err}") from None
    out.mkdir(parents=True, exist_ok=True)
    doc = result.to_json(config)
    doc.update(source=str(path), environment=environment())
    write_json(out / "grasps.json", doc)
    gr.write_grasp_meshes(out / "grasps.ply", result, config.gripper)
    from rich.table import Table

    table = Table(title=f"LoCoMo: {len(result.cloud):,} points, {result.candidates:,} candidates, "
                        f"{result.feasible:,} feasible")
    for col in ("rank", "score", "C1", "C2", "width (mm)", "position (m)"):
        table.add_column(col, justify="right")
    for i in range(len(result.score)):
        table.add_row(str(i + 1), f"{result.score[i]:.4f}", f"{result.contact[i, 0]:.4f}",
                      f"{result.contact[i, 1]:.4f}", f"{result.width[i] * 1e3:.1f}",
                      ",".join(f"{v:.3f}" for v in result.position[i]))
    console = _console()
    console.print(table)
    if not len(result.score):
        console.print("[yellow]no feasible grasp: rejected " + ", ".join(
            f"{k} {v}" for k, v in result.rejected.items()))
    console.print(f"wrote {out}/grasps.json and grasps.ply in {result.timings['total_s']:.2f} s")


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
    voxel_size: float = 0.001,
    radius: float = 0.008,
    near: float = 0.2,
    far: float = 10.0,
    out: Path = Path("out/cloud"),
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
      voxel_size: voxel leaf after assembly, metres.
      radius: ZMS radius rho, metres.
      near: near cut-off, metres (the thesis's complaint: a D435 sees from about 0.2 m).
      far: far cut-off, metres.
      out: output folder.
    """
    from jaxzms import pipeline
    from jaxzms.host import ZmsReport
    from jaxzms.io import captures
    from jaxzms.outputs import write_zms_outputs

    t0 = time.perf_counter()
    given = [bool(depth), bag is not None, bool(clouds)]
    if sum(given) != 1:
        raise SystemExit("jaxzms cloud: give exactly one of --depth, --bag or --clouds")
    try:
        if depth:
            if intrinsics is None:
                raise ValueError("--depth needs --intrinsics")
            views = captures.read_depth_views(depth, intrinsics, poses_file=poses, joints_file=joints,
                                              depth_scale=depth_scale)
        elif bag is not None:
            views = captures.read_bag(bag, depth_topic=depth_topic, info_topic=info_topic,
                                      cloud_topic=cloud_topic, base_frame=base_frame,
                                      depth_scale=0.001 if depth_scale is None else depth_scale)
        else:
            views = captures.read_point_views(clouds)
    except (OSError, ValueError) as err:
        raise SystemExit(f"jaxzms cloud: {err}") from None
    read_s = time.perf_counter() - t0
    if isinstance(views, captures.DepthViews):
        config = pipeline.CloudConfig(intrinsics=views.intrinsics, depth_min=near, depth_max=far)
        res, caps = pipeline.run_scan_clouds(views.depth[None], views.poses[None], voxel_size, radius, config)
        sources, kind = views.sources, "depth"
        extras = {"depth": views.depth, "camera_poses": views.poses}
    else:
        config = pipeline.CloudConfig(depth_min=near, depth_max=far)
        pts, valid = captures.pad_views(views)
        res, caps = pipeline.run_point_views(pts[None], valid[None], voxel_size, radius, config)
        sources, kind, extras = [str(c) for c in clouds] or [f"{bag}:{cloud_topic}"] * len(views), "points", {}
    n = int(res.count[0])
    report = ZmsReport(res.zms.shift[0][:n], res.zms.moment[0][:n], res.zms.count[0][:n], np.ones(n, bool),
                       radius, caps["max_nn"], caps["attempts"])
    vc = res.view_counts[0]
    summary = {
        "source": kind, "views": [{"view": i + 1, "from": src, "points": int(vc[0, i]), "after_z_crop": int(vc[1, i]),
                                   "after_view_voxel": int(vc[2, i]), "after_x_crop": int(vc[3, i])}
                                  for i, src in enumerate(sources)],
        "parameters": {"voxel_size_m": voxel_size, "radius_m": radius, "near_m": near, "far_m": far,
                       "base_frame": base_frame, "view_voxel_m": config.view_voxel,
                       "z_crop_m": config.z_crop, "x_crop_m": config.x_crop},
        "points_after_stage": {"views": int(vc[0].sum()), "z_crop": int(vc[1].sum()), "view_voxel": int(vc[2].sum()),
                               "assembled": int(res.stage_counts[0][0]), "x_crop": int(res.stage_counts[0][1]), "voxel": n},
        "timings_s": {"read": read_s, "compile": caps["compile_s"], "pipeline": caps["run_s"]},
    }
    write_zms_outputs(out, res.points[0][:n], report, summary, extra_arrays=extras)
    _console().print(f"{len(sources)} views -> {n:,} points at {voxel_size * 1e3:g} mm, ZMS at rho "
                     f"{radius * 1e3:g} mm: wrote {out}/ in {time.perf_counter() - t0:.1f} s")


def view(
    cloud: Annotated[Path | None, tyro.conf.Positional] = None,
    scene: str | None = None,
    grasps: Path | None = None,
    radius: float = 0.008,
    voxel_size: float = 0.0,
    host: str = "127.0.0.1",
    port: int = 8080,
    export_dir: Path = Path("out/view"),
) -> None:
    """Open the browser viewer: cloud, ZM points, ZMS vectors coloured by |n_rho|, live.

    Shows a cloud file (.pcd, .ply, .npy, .xyz), a `jaxzms scan` / `jaxzms cloud` output folder
    (with the robot at each scan pose and the camera frustums), or a fresh scan of --scene.
    Sliders recompute the voxel grid and the ZMS through the jitted kernels; click a point (or
    type its index) to see its ball, the point in red and its ZM; the export button writes what
    is shown into --export-dir. Prints the URL; a busy port moves to the next free one. Ctrl-C
    stops it.

    Args:
      cloud: a cloud file or a scan output folder.
      scene: scan this scene first (soda_can, bowl, mug, clutter, ...) instead of a file.
      grasps: a `jaxzms grasp` grasps.json whose grasps are drawn as gripper boxes.
      radius: initial ZMS radius rho, metres.
      voxel_size: initial voxel leaf, metres (0: the cloud as given).
      host: interface to serve on (0.0.0.0 to reach it from another machine).
      port: port to try first.
      export_dir: where the export button writes.
    """
    from jaxzms import viewer

    try:
        if (cloud is None) == (scene is None):
            raise ValueError("give a cloud file / scan folder, or --scene NAME")
        if scene is not None:
            from jaxzms import pipeline
            from jaxzms.sim import scan as sim_scan
            from jaxzms.sim import scene as scn

            config = pipeline.CloudConfig()
            sc = scn.named(scene)
            views = sim_scan.render_views([sc], config)
            res, _ = pipeline.run_scan_clouds(views.depth, views.poses, 0.001, radius, config)
            n = int(res.count[0])
            src = viewer.Source(res.points[0][:n], name=scene, camera_poses=views.poses[0], qpos=views.qpos,
                                intrinsics=(config.intrinsics.width, config.intrinsics.height))
        else:
            src = viewer.load_source(cloud)
        if grasps is not None:
            from jaxzms.grasp import load_grasps

            src.grasps, src.gripper = load_grasps(grasps)
        app = viewer.ViewerApp(src, radius=radius, voxel_size=voxel_size, host_name=host, port=port,
                               export_dir=export_dir)
    except (OSError, ValueError, KeyError) as err:
        raise SystemExit(f"jaxzms view: {err}") from None
    console = _console()
    if app.port != port:
        console.print(f"[yellow]port {port} is busy: serving on {app.port} instead")
    console.print(f"jaxzms view: open {app.url()}  ({len(app.cloud):,} points; Ctrl-C to stop)")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        app.stop()


SUBCOMMANDS = {"scan": scan, "cloud": cloud, "sweep": sweep, "grasp": grasp, "view": view, "demo": demo, "zms": zms, "voxel": voxel}


CACHE_ENV = "JAXZMS_COMPILE_CACHE"
"""Folder of JAX's persistent compilation cache for the CLI (default ~/.cache/jaxzms/xla;
`off` disables it): a rerun with the same shapes loads its compiled kernels instead of
compiling them again."""


def _compile_cache() -> None:
    import os

    import jax

    folder = os.environ.get(CACHE_ENV, str(Path.home() / ".cache" / "jaxzms" / "xla"))
    if folder.lower() == "off" or jax.config.jax_compilation_cache_dir:
        return  # off, or the user set JAX's own cache folder
    jax.config.update("jax_compilation_cache_dir", folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


def main(args: list[str] | None = None) -> None:
    """Entry point of the `jaxzms` command."""
    _compile_cache()
    tyro.extras.subcommand_cli_from_dict(
        SUBCOMMANDS,
        description="jaxzms: point clouds and Zero Moment Shift (ZMS) in JAX. Pick a subcommand.",
        args=args,
    )


if __name__ == "__main__":
    main()
