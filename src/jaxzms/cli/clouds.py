"""The point-cloud subcommands: demo, zms, voxel, scan, sweep, cloud, view (parsing and printing
only; the jobs are `jaxzms.tasks.jobs`, `jaxzms.sweeps`, `jaxzms.viewer.app`)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Literal

import tyro

from jaxzms.cli.common import Layout, Resolution, console, mm, table, warn_blind
from jaxzms.cloud.pipeline import CloudConfig, ZmsParams
from jaxzms.sim.scene_registry import SceneChoice
from jaxzms.sim.sensor import SensorName


def _print_zms(out: Path, result: dict, timings: dict) -> None:
    report, n = result["report"], result["points"]
    row = (f"{n:,}", f"{report.count.mean():.1f}" if n else "-",
           f"{report.norm.mean() * 1e3:.4f}" if n else "-", f"{report.norm.max(initial=0) * 1e3:.4f}",
           report.cell_capacity, f"{sum(timings.values()):.2f}")
    table(f"ZMS at rho = {report.radius * 1e3:g} mm", ("points", "mean ball", "mean |n_rho| (mm)",
           "max |n_rho| (mm)", "cell capacity", "time (s)"), [row])
    console().print(f"wrote {out}/: cloud.pcd zms_array.txt zm_cloud.pcd results.npz summary.json")


def _zms_job(cloud, out: Path, voxel_size: float, radius: float, params: dict, demo_index, timings):
    from jaxzms.tasks import jobs

    result = jobs.zms_folder(cloud, voxel_size, radius, out, params, demo_index, timings)
    if result["dropped"]:
        console().print(f"[yellow]dropped {result['dropped']:,} of {len(cloud):,} rows with NaN or inf "
                         "coordinates")
    _print_zms(out, result, timings)


def demo(out: Path = Path("out/demo"), voxel_size: float = 0.001, radius: float = 0.008, seed: int = 0,
         demo_index: int | None = 7) -> None:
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
    from jaxzms.cloud.shapes import demo_scene

    t0 = time.perf_counter()
    cloud = demo_scene(seed=seed)
    params = {"source": "generated demo scene", "seed": seed, "voxel_size_m": voxel_size, "radius_m": radius}
    _zms_job(cloud, out, voxel_size, radius, params, demo_index, {"generate_s": time.perf_counter() - t0})


def zms(cloud: Annotated[Path, tyro.conf.Positional], out: Path = Path("out/zms"), voxel_size: float = 0.0,
        radius: float = 0.008, demo_index: int | None = None) -> None:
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
    params = {"source": str(cloud), "voxel_size_m": voxel_size, "radius_m": radius}
    _zms_job(points, out, voxel_size, radius, params, demo_index, {"read_s": time.perf_counter() - t0})


def voxel(cloud: Annotated[Path, tyro.conf.Positional], out: Path, voxel_size: float = 0.001) -> None:
    """Voxel-grid downsample a cloud file (PCL VoxelGrid semantics) and write .pcd or .ply.

    Args:
      cloud: input point cloud file (.pcd, .ply, .npy, .xyz).
      out: output file, .pcd or .ply.
      voxel_size: leaf size, metres.
    """
    from jaxzms.tasks import jobs

    r = jobs.voxel_file(cloud, out, voxel_size)
    if r["finite"] < r["input"]:
        console().print(f"[yellow]dropped {r['input'] - r['finite']:,} rows with NaN or inf coordinates")
    console().print(f"{r['finite']:,} points -> {r['voxels']:,} voxels at {voxel_size * 1e3:g} mm: {out}")


def scan(choice: SceneChoice = SceneChoice(), worlds: int = 1, seed: int = 0,
         trajectory: Literal["thesis", "look-at"] = "thesis", resolution: Resolution = "640x480",
         depth_unit: float = 0.0, renderer: Literal["auto", "mujoco", "warp"] = "auto",
         export_views: Path | None = None, out: Path = Path("out/scan"), params: ZmsParams = ZmsParams(),
         config: CloudConfig = CloudConfig(), sensor: SensorName = "ideal") -> None:
    """Scan a simulated workcell scene: six depth views, assembled cloud, voxel grid, ZMS.

    The UR5 moves through the thesis's poses (or a look-at trajectory), the wrist D435 takes a
    depth image at each, and the views are deprojected, cropped, voxelised, assembled in
    base_link, voxelised again and given their ZMS, all in one jitted function batched over
    worlds. Writes cloud.pcd, zms_array.txt, zm_cloud.pcd, results.npz and summary.json into
    OUT (OUT/world_NNN/ for several worlds).

    Args:
      choice: the scene (--scene, --object, --object-scale, --layout, --clutter-objects).
      worlds: number of scenes scanned in one batch (clutter: seeds seed, seed+1, ...).
      seed: seed of the clutter layout and of the depth noise.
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
      sensor: the depth sensor model (`jaxzms.sim.sensor`, seeded by --seed).
    """
    from jaxzms.sim.scan import blind_views
    from jaxzms.sim.sensor import sensor_by_name
    from jaxzms.tasks import jobs

    t0 = time.perf_counter()
    jobs.check_separate(export_views, out)
    scenes = choice.scenes(worlds, seed)
    views, cloud, info, _ = jobs.scan_folder(
        scenes, out, params=params, config=config, trajectory=trajectory, resolution=resolution,
        renderer=renderer, depth_unit=depth_unit, seed=seed, export_views_to=export_views,
        scene_parameters=choice.parameters(), t_start=t0, sensor=sensor_by_name(sensor))
    warn_blind(blind_views(views))
    rows = [(r["world"], r["scene"], f"{r['points']:,}", mm(r["mean_norm_m"]), f"{views.render_s:.2f}",
             f"{info.compile_s:.2f}", f"{info.run_s:.2f}") for r in jobs.scan_rows(scenes, cloud)]
    table(f"scan: {len(scenes)} world(s) x {views.depth.shape[1]} views at {resolution}",
           ("world", "scene", "points", "mean |n_rho| (mm)", "render (s)", "compile (s)", "pipeline (s)"),
           rows)
    console().print(f"wrote {out}/ in {time.perf_counter() - t0:.1f} s")


def sweep(
    scenes: tuple[str, ...] = ("soda_can", "bowl", "mug", "two_cubes", "door_handle", "clutter"),
    voxel_sizes: tuple[float, ...] = (0.0005, 0.001, 0.002, 0.004, 0.005, 0.007),
    radii: tuple[float, ...] = (0.001, 0.002, 0.004, 0.008, 0.012, 0.016, 0.032),
    near: tuple[float, ...] = (CloudConfig.depth_min,), noise_px: tuple[float, ...] = (CloudConfig.noise_px,),
    seed: int = 0, resolution: Resolution = "640x480", trajectory: Literal["thesis", "look-at"] = "thesis",
    layout: Layout = "drop", out: Path = Path("out/sweep"), ray: str | None = None,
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
    from jaxzms.sweeps import zms_sweep as sw
    from jaxzms.tasks import jobs

    t0 = time.perf_counter()
    todo = sw.groups(scenes, voxel_sizes, near, noise_px, seed, layout=layout)
    stats = jobs.sweep_folder(out, todo, radii, resolution=resolution, trajectory=trajectory, ray=ray)
    names = (("cluster_s", "starting Ray"), ("render_s", "rendering"),
             ("compile_wait_s", "waiting for compiles"), ("groups_s", "groups"), ("write_s", "writing"))
    parts = [f"{name} {stats[key]:.1f} s" for key, name in names if key in stats]
    console().print(f"{stats['computed']} groups computed, {stats['skipped']} already done; "
                     f"{stats['rows']} rows in {out}/results.csv ({time.perf_counter() - t0:.1f} s"
                     + (f": {', '.join(parts)})" if parts else ")"))


def cloud(depth: tuple[Path, ...] = (), intrinsics: Path | None = None, poses: Path | None = None,
          joints: Path | None = None, bag: Path | None = None, depth_topic: str | None = None,
          info_topic: str | None = None, cloud_topic: str | None = None, clouds: tuple[Path, ...] = (),
          base_frame: str = "base_link", depth_scale: float | None = None, out: Path = Path("out/cloud"),
          params: ZmsParams = ZmsParams(), config: CloudConfig = CloudConfig()) -> None:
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
    from jaxzms.tasks import jobs

    r = jobs.cloud_folder(out, params=params, config=config, depth=depth, intrinsics=intrinsics,
                          poses=poses, joints=joints, bag=bag, depth_topic=depth_topic, info_topic=info_topic,
                          cloud_topic=cloud_topic, clouds=clouds, base_frame=base_frame,
                          depth_scale=depth_scale)
    console().print(f"{r['views']} views -> {r['points']:,} points at {params.voxel_size * 1e3:g} mm, "
                     f"ZMS at rho {params.radius * 1e3:g} mm: wrote {out}/ in {r['seconds']:.1f} s")


def view(cloud: Annotated[Path | None, tyro.conf.Positional] = None, scene: str | None = None,
         layout: Layout = "drop", grasps: Path | None = None, radius: float = ZmsParams.radius,
         voxel_size: float = 0.0, host: str = "127.0.0.1", port: int = 8080,
         export_dir: Path = Path("out/view")) -> None:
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
      grasps: a `jaxzms grasp` grasps.json whose grasps are drawn as gripper boxes (by type).
      radius: initial ZMS radius rho, metres.
      voxel_size: initial voxel leaf, metres (0: the cloud as given).
      host: interface to serve on (0.0.0.0 to reach it from another machine).
      port: port to try first.
      export_dir: where the export button writes.
    """
    from jaxzms.tasks import jobs
    from jaxzms.viewer.app import app as viewer
    from jaxzms.viewer.app import replay

    if (cloud is None) == (scene is None):
        raise ValueError("give a cloud file / scan folder, or --scene NAME")
    if scene is None and replay.is_trial_folder(cloud):  # a `jaxzms trial` folder: replay it
        app = viewer.ReplayApp(replay.load_replay(cloud), host_name=host, port=port)
        shown = f"{len(app.replay.rows)} trials"
    else:
        src = jobs.scan_source(scene, radius, layout) if scene is not None else viewer.load_source(cloud)
        if grasps is not None:
            from jaxzms.grasping import load_grasps

            src.grasps, src.gripper = load_grasps(grasps)
        app = viewer.ViewerApp(src, radius=radius, voxel_size=voxel_size, host_name=host, port=port,
                               export_dir=export_dir)
        shown = f"{len(app.cloud):,} points"
    if app.port != port:
        console().print(f"[yellow]port {port} is busy: serving on {app.port} instead")
    console().print(f"jaxzms view: open {app.url()}  ({shown}; Ctrl-C to stop)")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        app.stop()


__all__ = ["cloud", "demo", "scan", "sweep", "view", "voxel", "zms"]
