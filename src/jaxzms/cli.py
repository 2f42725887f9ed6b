"""The `jaxzms` command line: one subcommand per job (`jaxzms --help` lists them).

Parsing and printing only: every job is a library function (`jaxzms.tasks.jobs`, `sweep`,
`outcome_sweep`, `viewer`) that the experiments call too. A subcommand's options are the
library's own config dataclasses where it has them (`CloudConfig`, `ZmsParams`, `GraspConfig`,
`scene_registry.SceneChoice`): tyro reads their fields, defaults and attribute docstrings, so a
flag has one default, one help text and one meaning in every command. Errors of the library
(bad input, missing files, capacities that cannot grow) reach `main`, which turns them into one
line and a non-zero exit.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from pathlib import Path
from typing import Annotated, Literal

import tyro

from jaxzms.cloud.pipeline import CloudConfig, ZmsParams
from jaxzms.grasping import GraspConfig
from jaxzms.sim.gripper_physics import GripperPhysics
from jaxzms.sim.gripper_specs import GRIPPER_BY_NAME, Gripper
from jaxzms.sim.scene_registry import SceneChoice

Resolution = Literal["1280x720", "848x480", "640x480", "424x240"]
Layout = Literal["drop", "grid"]
Backend = Literal["mujoco", "mjx", "mjx-warp"]


def _console():
    from rich.console import Console

    return Console(stderr=True)


def _table(title: str, columns, rows, justify: str = "right"):
    from rich.table import Table

    table = Table(title=title)
    for col in columns:
        table.add_column(col, justify=justify)
    for row in rows:
        table.add_row(*map(str, row))
    _console().print(table)


def _mm(metres: float) -> str:
    return "-" if math.isnan(metres) else f"{metres * 1e3:.4f}"


def _print_zms(out: Path, result: dict, timings: dict) -> None:
    report, n = result["report"], result["points"]
    row = (f"{n:,}", f"{report.count.mean():.1f}" if n else "-",
           f"{report.norm.mean() * 1e3:.4f}" if n else "-", f"{report.norm.max(initial=0) * 1e3:.4f}",
           report.cell_capacity, f"{sum(timings.values()):.2f}")
    _table(f"ZMS at rho = {report.radius * 1e3:g} mm", ("points", "mean ball", "mean |n_rho| (mm)",
           "max |n_rho| (mm)", "cell capacity", "time (s)"), [row])
    _console().print(f"wrote {out}/: cloud.pcd zms_array.txt zm_cloud.pcd results.npz summary.json")


def _zms_job(cloud, out: Path, voxel_size: float, radius: float, params: dict, demo_index, timings):
    from jaxzms.tasks import jobs

    result = jobs.zms_folder(cloud, voxel_size, radius, out, params, demo_index, timings)
    if result["dropped"]:
        _console().print(f"[yellow]dropped {result['dropped']:,} of {len(cloud):,} rows with NaN or inf "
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
        _console().print(f"[yellow]dropped {r['input'] - r['finite']:,} rows with NaN or inf coordinates")
    _console().print(f"{r['finite']:,} points -> {r['voxels']:,} voxels at {voxel_size * 1e3:g} mm: {out}")


def _warn_blind(blind) -> None:
    for w, v, seen in blind:
        _console().print(f"[yellow]warning: world {w} view {v + 1} sees only {seen} object pixels")


def scan(choice: SceneChoice = SceneChoice(), worlds: int = 1, seed: int = 0,
         trajectory: Literal["thesis", "look-at"] = "thesis", resolution: Resolution = "640x480",
         depth_unit: float = 0.0, renderer: Literal["auto", "mujoco", "warp"] = "auto",
         export_views: Path | None = None, out: Path = Path("out/scan"), params: ZmsParams = ZmsParams(),
         config: CloudConfig = CloudConfig()) -> None:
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
    """
    from jaxzms.sim.scan import blind_views
    from jaxzms.tasks import jobs

    t0 = time.perf_counter()
    jobs.check_separate(export_views, out)
    scenes = choice.scenes(worlds, seed)
    views, cloud, info, _ = jobs.scan_folder(
        scenes, out, params=params, config=config, trajectory=trajectory, resolution=resolution,
        renderer=renderer, depth_unit=depth_unit, seed=seed, export_views_to=export_views,
        scene_parameters=choice.parameters(), t_start=t0)
    _warn_blind(blind_views(views))
    rows = [(r["world"], r["scene"], f"{r['points']:,}", _mm(r["mean_norm_m"]), f"{views.render_s:.2f}",
             f"{info.compile_s:.2f}", f"{info.run_s:.2f}") for r in jobs.scan_rows(scenes, cloud)]
    _table(f"scan: {len(scenes)} world(s) x {views.depth.shape[1]} views at {resolution}",
           ("world", "scene", "points", "mean |n_rho| (mm)", "render (s)", "compile (s)", "pipeline (s)"),
           rows)
    _console().print(f"wrote {out}/ in {time.perf_counter() - t0:.1f} s")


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
    _console().print(f"{stats['computed']} groups computed, {stats['skipped']} already done; "
                     f"{stats['rows']} rows in {out}/results.csv ({time.perf_counter() - t0:.1f} s"
                     + (f": {', '.join(parts)})" if parts else ")"))


def _types_table() -> None:
    from jaxzms.grasping import registry

    _table("grasp types and rankers (jaxzms.grasping.registry)", ("kind", "name", "what"),
           registry.describe(), justify="left")


def grasp(cloud: Annotated[Path | None, tyro.conf.Positional] = None, out: Path = Path("out/grasp"),
          exhaustive: bool = False, type: str = "antipodal", ranker: str = "locomo", types: bool = False,
          config: GraspConfig = GraspConfig()) -> None:
    """Rank parallel-jaw grasps on a cloud by LoCoMo (Local Contact Moment matching).

    The cloud is voxelised, given its ZMS at rho and PCA normals; antipodal point pairs that fit
    the gripper's stroke are tried at several rotations about the closing axis, scored by
    R = C_1^0.5 C_2^0.5 (thesis eqs. 2.5-2.9) and rejected where the fingers, the palm or the
    bench collide. Writes OUT/grasps.json (poses in the cloud's frame: position, quaternion
    x y z w, width, score, C_i, grasp type) and OUT/grasps.ply (the top grasps' gripper boxes,
    for MeshLab, Open3D or the viewer).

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
    from jaxzms.tasks import jobs

    if types:
        return _types_table()
    if cloud is None:
        raise ValueError("give a cloud file or scan folder (or --types)")
    r = jobs.grasp_folder(cloud, out, config, exhaustive=exhaustive, grasp_type=type, ranker=ranker)
    rows = [(i + 1, r.type[i], f"{r.score[i]:.4f}", f"{r.contact[i, 0]:.4f}", f"{r.contact[i, 1]:.4f}",
             f"{r.width[i] * 1e3:.1f}", ",".join(f"{v:.3f}" for v in r.position[i]))
            for i in range(len(r.score))]
    _table(f"LoCoMo: {len(r.cloud):,} points, {r.candidates:,} candidates, {r.feasible:,} feasible",
           ("rank", "type", "score", "C1", "C2", "width (mm)", "position (m)"), rows)
    if not len(r.score):
        why = ", ".join(f"{k} {v}" for k, v in r.rejected.items())
        _console().print(f"[yellow]no feasible grasp: rejected {why}")
    _console().print(f"wrote {out}/grasps.json and grasps.ply in {r.timings['total_s']:.2f} s")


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
    _console().print(f"{r['views']} views -> {r['points']:,} points at {params.voxel_size * 1e3:g} mm, "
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
        _console().print(f"[yellow]port {port} is busy: serving on {app.port} instead")
    _console().print(f"jaxzms view: open {app.url()}  ({shown}; Ctrl-C to stop)")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        app.stop()


def trial(
    scan_dir: Annotated[Path | None, tyro.conf.Positional] = None,
    choice: SceneChoice = SceneChoice(),
    top_k: int = GraspConfig.top_k,
    gripper: Annotated[Gripper, GRIPPER_BY_NAME] = GraspConfig.gripper,
    voxel_size: float = GraspConfig.voxel_size,
    radius: float = GraspConfig.radius,
    grip_force: float = GripperPhysics.grip_force,
    pad_friction: float = GripperPhysics.pad_friction,
    trials_per_grasp: int = 1,
    seed: int = 0,
    backend: Backend = "mujoco",
    type: str = "antipodal",
    ranker: Literal["verified", "locomo", "random"] = "verified",
    occlusion: bool = True,
    out: Path = Path("out/trial"),
) -> None:
    """Execute the best LoCoMo grasps in MuJoCo on the scanned objects: each holds or fails.

    The grasps are planned on the sensed cloud and executed on the true objects of the same
    scene: open at a pre-grasp pose 10 cm back along the approach, move in, close with the
    force limit, lift 20 cm, shake +-5 cm along x and y; success = the object still between
    the pads and >= 10 cm up after the lift and the shake (as VGN / GIGA judge); a touch or
    push on the approach is recorded (approach_contact, push_m, first_contact) for the clean
    rate. Failures: collision (touched or pushed on the approach, not held), empty, slip (lost
    in the lift), drop (in the shake). Writes OUT/trials.csv, summary.json (success@1,
    success@k, clean rates, failures, resting pose), trials.png, trajectories.npz, grasps.json.

    Args:
      scan_dir: a `jaxzms scan` output folder (its scene is read from summary.json); without
        it the scene options' scene is scanned first, with the scan's defaults.
      choice: the scene to scan when no SCAN_DIR is given.
      top_k: grasps tried, best first.
      gripper: Robotiq preset (the ranking and the physics use the same one).
      voxel_size: the ranking's voxel leaf, metres (GraspConfig's).
      radius: the ranking's ZMS radius rho, metres (GraspConfig's).
      grip_force: finger force limit, N (a 2F-85 gives 20-235 N).
      pad_friction: Coulomb friction of the pads (silicone on dry objects: 0.8-1.2).
      trials_per_grasp: trials per grasp; trial 0 at the planned pose, the rest with seeded
        +-2 mm / 2 degree pose noise.
      seed: seed of the pose noise and of --pose drop's orientation.
      backend: C MuJoCo (rollout on every core), MJX (one jitted, vmapped call; for GPUs) or
        MJX through MuJoCo Warp (mjx-warp: GPUs; needs warp-lang).
      type: the grasp type (`jaxzms grasp --types` lists them).
      ranker: "verified" (the best 10 tried first in simulation on a model of the sensed cloud
        and unknown space, never the true mesh, ranked by simulated success), "locomo"
        (LoCoMo's R) or "random" (feasible candidates in a seeded random order).
      occlusion: reject candidates that sweep through space no view saw free (not with SCAN_DIR).
      out: output folder.
    """
    from jaxzms.sim.execution import TrialConfig
    from jaxzms.sim.scan import blind_views
    from jaxzms.tasks import jobs

    t0 = time.perf_counter()
    grasp_config = dataclasses.replace(GraspConfig(), gripper=gripper, top_k=top_k, voxel_size=voxel_size,
                                       radius=radius)
    physics = dataclasses.replace(GripperPhysics(), grip_force=grip_force, pad_friction=pad_friction)
    sc, cloud, source, views = jobs.scene_and_cloud(scan_dir, [] if scan_dir else choice.scenes(1, seed))
    _warn_blind(blind_views(views) if views is not None else [])
    s = jobs.trial_folder(out, sc, cloud, source, grasp_config,
                          TrialConfig(gripper=gripper, physics=physics), backend=backend,
                          trials_per_grasp=trials_per_grasp, seed=seed, grasp_type=type, ranker=ranker,
                          views=views, occlusion=occlusion, t_start=t0)
    _table(f"grasp trials: {s['trials']} trials of {s['grasps']} {'/'.join(s['grasp_types'])} grasps "
           f"({s['backend']}, {s['trials_per_min']:,.0f} trials/min)", ("rank", "success rate", "trials"),
           [(r + 1, f"{rate:.2f}", s["trials_per_grasp"]) for r, rate in enumerate(s["per_rank_success"])])
    failures = ", ".join(f"{k} {v}" for k, v in s["failures"].items() if k != "none")
    _console().print(f"success@1 {s['success_at_1']:.2f}, success@{s['k']} {s['success_at_k']:.2f}; "
                     f"failures: {failures}\nwrote {out}/: trials.csv summary.json trials.png "
                     "trajectories.npz grasps.json")


def trial_sweep(scenes: tuple[str, ...] = ("soda_can", "cube", "mug"),
                voxel_sizes: tuple[float, ...] = (0.002, 0.004, 0.006),
                radii: tuple[float, ...] = (0.008, 0.016, 0.024), top_k: int = 5, trials_per_grasp: int = 2,
                seed: int = 0, layout: Layout = "drop", out: Path = Path("out/trial_sweep"),
                ray: str | None = None) -> None:
    """Sweep LoCoMo's voxel size x rho judged by outcome: grasp success in physics, resumably.

    Each scene is scanned once; for every (voxel size, rho) its top-k LoCoMo grasps are executed
    in MuJoCo (the `jaxzms trial` protocol, C rollout). Finished groups are written atomically
    to OUT/groups/; rerunning the same command skips them (even after SIGKILL). OUT/results.csv
    has one row per scene x voxel size x rho: feasible candidates, success@1, success@k, failures
    by mode, mean LoCoMo score, seconds.

    Args:
      scenes: object names or "clutter" (rows say clutter_drop or clutter_grid).
      voxel_sizes: the ranking's voxel leaves, metres.
      radii: the ranking's ZMS radii rho, metres.
      top_k: grasps tried per group, best first.
      trials_per_grasp: trials per grasp (trial 0 nominal, the rest with seeded pose noise).
      seed: seed of the pose noise.
      layout: clutter's layout: settled ("drop") or upright and apart ("grid").
      out: output folder.
      ray: run the groups as Ray tasks split by scene across workers (pip install -e ".[ray]"):
        local[:N] starts a local cluster of N workers, or a running cluster's address (host:port,
        or auto), as `jaxzms sweep --ray`.
    """
    from jaxzms.sweeps import outcome as ts

    t0 = time.perf_counter()
    stats = ts.sweep_trials(out, ts.trial_groups(scenes, voxel_sizes, radii, layout=layout), top_k=top_k,
                            trials_per_grasp=trials_per_grasp, seed=seed, ray=ray)
    _console().print(f"{stats['computed']} groups computed, {stats['skipped']} already done; {stats['rows']} "
                     f"rows in {out}/results.csv ({time.perf_counter() - t0:.1f} s)")


def clear(
    choice: SceneChoice = SceneChoice(scene="clutter", clutter_objects=8),
    objects: tuple[Path, ...] = (),
    seed: int = 0,
    gripper: Annotated[Gripper, GRIPPER_BY_NAME] = GraspConfig.gripper,
    voxel_size: float = GraspConfig.voxel_size, radius: float = GraspConfig.radius,
    grip_force: float = GripperPhysics.grip_force, pad_friction: float = GripperPhysics.pad_friction,
    types: tuple[str, ...] = ("antipodal", "rim", "pinch", "edge"), ranker: str = "locomo",
    max_failures: int = 3, push: bool = True,
    out: Path = Path("out/clear"),
) -> None:
    """Clear a bench: scan, execute the best grasp (or push), take away what was lifted, rescan.

    Every attempt is one grasp trial (the `jaxzms trial` protocol, C MuJoCo) in the world that
    was scanned, with every object free: a grasp may push or topple its neighbours, and the
    next scan sees the world the physics left, settled again. Stops when the bench is empty,
    after --max-failures failed attempts in a row (the benchmark protocol uses 2), or when no
    feasible grasp is found (where none is, a flat part is first pushed to the bench's edge for
    the `edge` type: an attempt, not a grasp attempt). Writes OUT/attempts.csv, clearing.png and
    summary.json (objects, cleared, attempts, pushes, success_rate = held / grasps attempted,
    percent_cleared, stop_reason, failures by mode).

    Args:
      choice: the scene ("clutter": a pile of --clutter-objects, or an object name); --layout
        "pile" (dropped into a 20 cm box, settled, the box removed) and "packed" (each in its
        resting pose, side by side), the VGN / GIGA benchmark's, place the meshes of --objects.
      objects: mesh files (.obj, .stl, .ply; --object-scale applies) to clear instead, each once.
      seed: the layout's seed.
      gripper: Robotiq preset (the ranking and the physics use the same one).
      voxel_size: the ranking's voxel leaf, metres (the `rim` type sets its own).
      radius: the ranking's ZMS radius rho, metres (the `rim` type sets its own).
      grip_force: finger force limit, N (a 2F-85 gives 20-235 N).
      pad_friction: Coulomb friction of the pads.
      types: grasp types tried in order at each attempt (`jaxzms grasp --types`).
      ranker: the ranker of each type's feasible candidates.
      max_failures: failed grasp attempts in a row that end the run.
      push: push a part to the bench's edge where no type finds a grasp (--no-push: stop).
      out: output folder.
    """
    from jaxzms.kernels.checks import capacity
    from jaxzms.sim.scene_registry import user_bench
    from jaxzms.tasks import clearing, jobs

    capacity("--max-failures", max_failures)
    if objects:
        sc = user_bench(objects, choice.layout, seed, scale=choice.object_scale)
    elif choice.layout in ("pile", "packed"):
        raise ValueError(f"--layout {choice.layout} places the meshes of --objects; give some")
    else:
        sc = choice.scenes(1, seed)[0]
    physics = dataclasses.replace(GripperPhysics(), grip_force=grip_force, pad_friction=pad_friction)
    grasps = dataclasses.replace(GraspConfig(), voxel_size=voxel_size, radius=radius)
    config = clearing.ClearingConfig(max_failures=max_failures, grasps=grasps, types=tuple(types),
                                     ranker=ranker, push=push).with_gripper(gripper, physics)
    s = jobs.clear_folder(out, sc, config)
    cols = ("attempt", "objects", "target", "outcome", "type", "cleared", "lost")
    rows = [(a["attempt"] + 1, a["objects_before"], a["target"] or "-", a["failure"] if not a["success"]
             else "held", a["type"] or "-", a["cleared"] or "-", a["lost"] or "-") for a in s["attempt_rows"]]
    _table(f"clearing {s['scene']}: {s['cleared']} of {s['objects']} objects cleared in {s['attempts']} "
           "attempts", cols, rows, justify="left")
    per, share, rate = s["attempts_per_cleared"], s["cleared_fraction"] or 0.0, s["success_rate"]
    rate = "-" if rate is None else f"{rate:.2f}"
    _console().print(f"cleared {share:.0%} of the objects, success rate {rate}, "
                     f"{'-' if per is None else f'{per:.2f}'} attempts per cleared object (stopped: "
                     f"{s['stop_reason']}); wrote {out}/: attempts.csv clearing.png summary.json")


SUBCOMMANDS = {"scan": scan, "cloud": cloud, "sweep": sweep, "grasp": grasp, "trial": trial,
               "trial-sweep": trial_sweep, "clear": clear, "view": view, "demo": demo, "zms": zms,
               "voxel": voxel}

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
    from jaxzms.cloud.capacity import CapacityError

    argv = sys.argv[1:] if args is None else list(args)
    name = next((a for a in argv if a in SUBCOMMANDS), "")
    _compile_cache()
    try:
        tyro.extras.subcommand_cli_from_dict(
            SUBCOMMANDS, args=argv, config=(tyro.conf.OmitArgPrefixes,),
            description="jaxzms: point clouds and Zero Moment Shift (ZMS) in JAX. Pick a subcommand.")
    except (OSError, ValueError, KeyError, CapacityError) as err:
        if os.environ.get(TRACEBACK_ENV) == "1":
            raise
        message = err.args[0] if isinstance(err, KeyError) and err.args else err
        raise SystemExit(f"jaxzms {name}: {message}".replace("  ", " ")) from None


if __name__ == "__main__":
    main()
