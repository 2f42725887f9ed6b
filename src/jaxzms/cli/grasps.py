"""The grasping subcommands: grasp, trial, trial-sweep, clear (parsing and printing only; the
jobs are `jaxzms.tasks.jobs` and `jaxzms.sweeps.outcome`). Each plans through the one planner,
`--types/--type`, `--ranker`, `--rerank`, `--fallbacks`, `--occlusion` meaning the same in all
four (`jaxzms.grasping.planner.PlannerConfig`; defaults: `registry.PLANNER_DEFAULTS`)."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Annotated, Literal

import tyro

from jaxzms.cli.common import Backend, Layout, console, table, warn_blind
from jaxzms.grasping import GraspConfig
from jaxzms.grasping.planner import PlannerConfig
from jaxzms.sim.gripper_physics import GripperPhysics
from jaxzms.sim.gripper_specs import GRIPPER_BY_NAME, Gripper
from jaxzms.sim.scene_registry import SceneChoice
from jaxzms.sim.sensor import SensorName, sensor_by_name


def _types_table() -> None:
    from jaxzms.grasping import registry

    table("grasp types, rankers and rerankers (jaxzms.grasping.registry)", ("kind", "name", "what"),
           registry.describe(), justify="left")


def grasp(cloud: Annotated[Path | None, tyro.conf.Positional] = None, out: Path = Path("out/grasp"),
          exhaustive: bool = False, list: bool = False, config: GraspConfig = GraspConfig(),
          plan: PlannerConfig = PlannerConfig.for_command("grasp")) -> None:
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
      list: list the registered grasp types, rankers and rerankers, and stop.
      config: LoCoMo's settings.
      plan: the planner (grasp types in order, ranker, rerankers; `--list` names them).
    """
    from jaxzms.tasks import jobs

    if list:
        return _types_table()
    if cloud is None:
        raise ValueError("give a cloud file or scan folder (or --list)")
    r = jobs.grasp_folder(cloud, out, config, exhaustive=exhaustive, planner=plan)
    rows = [(i + 1, r.type[i], f"{r.score[i]:.4f}", f"{r.contact[i, 0]:.4f}", f"{r.contact[i, 1]:.4f}",
             f"{r.width[i] * 1e3:.1f}", ",".join(f"{v:.3f}" for v in r.position[i]))
            for i in range(len(r.score))]
    table(f"LoCoMo: {len(r.cloud):,} points, {r.candidates:,} candidates, {r.feasible:,} feasible",
           ("rank", "type", "score", "C1", "C2", "width (mm)", "position (m)"), rows)
    if not len(r.score):
        why = ", ".join(f"{k} {v}" for k, v in r.rejected.items())
        console().print(f"[yellow]no feasible grasp: rejected {why}")
    console().print(f"wrote {out}/grasps.json and grasps.ply in {r.timings['total_s']:.2f} s")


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
    plan: PlannerConfig = PlannerConfig.for_command("trial"),
    sensor: SensorName | None = None,
    fusion: Literal["auto", "none", "tsdf"] = "auto",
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
      plan: the planner: grasp types, ranker, rerankers (`jaxzms grasp --list`); by default
        `--rerank verified`: the best 10 tried first in simulation on a model of the sensed
        cloud and unknown space (never the true mesh), ranked by simulated success
        (`--rerank` with nothing after it: LoCoMo's order; `--ranker random`: the baseline).
        --no-occlusion keeps candidates that sweep space no view saw free (SCAN_DIR has no views).
      sensor: the depth sensor of a scan made here (`jaxzms.sim.sensor`, seeded; default d435).
      fusion: that scan's cloud from each view, or from the views' TSDF (`CloudConfig.fusion`;
        auto: the TSDF for a noisy sensor, each view for the ideal one).
      out: output folder.
    """
    from jaxzms.sim.execution import TrialConfig
    from jaxzms.sim.scan import blind_views
    from jaxzms.tasks import jobs

    t0 = time.perf_counter()
    grasp_config = dataclasses.replace(GraspConfig(), gripper=gripper, top_k=top_k, voxel_size=voxel_size,
                                       radius=radius)
    physics = dataclasses.replace(GripperPhysics(), grip_force=grip_force, pad_friction=pad_friction)
    sc, cloud, source, views = jobs.scene_and_cloud(scan_dir, [] if scan_dir else choice.scenes(1, seed),
                                                    sensor=sensor or ("ideal" if scan_dir else "d435"),
                                                    fusion=fusion, seed=seed)
    warn_blind(blind_views(views) if views is not None else [])
    s = jobs.trial_folder(out, sc, cloud, source, grasp_config, TrialConfig(gripper=gripper, physics=physics),
                          backend=backend, trials_per_grasp=trials_per_grasp, seed=seed, planner=plan,
                          views=views, t_start=t0)
    table(f"grasp trials: {s['trials']} trials of {s['grasps']} {'/'.join(s['grasp_types'])} grasps "
           f"({s['backend']}, {s['trials_per_min']:,.0f} trials/min)", ("rank", "success rate", "trials"),
           [(r + 1, f"{rate:.2f}", s["trials_per_grasp"]) for r, rate in enumerate(s["per_rank_success"])])
    failures = ", ".join(f"{k} {v}" for k, v in s["failures"].items() if k != "none")
    console().print(f"success@1 {s['success_at_1']:.2f}, success@{s['k']} {s['success_at_k']:.2f}; "
                     f"failures: {failures}\nwrote {out}/: trials.csv summary.json trials.png "
                     "trajectories.npz grasps.json")


def trial_sweep(scenes: tuple[str, ...] = ("soda_can", "cube", "mug"),
                voxel_sizes: tuple[float, ...] = (0.002, 0.004, 0.006),
                radii: tuple[float, ...] = (0.008, 0.016, 0.024), top_k: int = 5, trials_per_grasp: int = 2,
                seed: int = 0, layout: Layout = "drop", out: Path = Path("out/trial_sweep"),
                ray: str | None = None, sensor: SensorName = "ideal",
                plan: PlannerConfig = PlannerConfig.for_command("trial-sweep")) -> None:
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
      sensor: the depth camera of each scene's scan: "ideal" or "d435" (`jaxzms.sim.sensor`).
      plan: the planner at every setting (`jaxzms grasp --list`).
    """
    from jaxzms.sweeps import outcome as ts

    t0 = time.perf_counter()
    stats = ts.sweep_trials(out, ts.trial_groups(scenes, voxel_sizes, radii, layout=layout), top_k=top_k,
                            trials_per_grasp=trials_per_grasp, seed=seed, ray=ray, planner=plan,
                            sensor=None if sensor == "ideal" else sensor_by_name(sensor))
    console().print(f"{stats['computed']} groups computed, {stats['skipped']} already done; {stats['rows']} "
                     f"rows in {out}/results.csv ({time.perf_counter() - t0:.1f} s)")


def clear(
    choice: SceneChoice = SceneChoice(scene="clutter", clutter_objects=8),
    objects: tuple[Path, ...] = (),
    seed: int = 0,
    gripper: Annotated[Gripper, GRIPPER_BY_NAME] = GraspConfig.gripper,
    voxel_size: float = GraspConfig.voxel_size, radius: float = GraspConfig.radius,
    grip_force: float = GripperPhysics.grip_force, pad_friction: float = GripperPhysics.pad_friction,
    plan: PlannerConfig = PlannerConfig.for_command("clear"), max_failures: int = 3, push: bool = True,
    sensor: SensorName = "ideal",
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
      plan: the planner of each attempt: grasp types tried in order, ranker, rerankers
        (`jaxzms grasp --list`).
      max_failures: failed grasp attempts in a row that end the run.
      push: push a part to the bench's edge where no type finds a grasp (--no-push: stop).
      sensor: the depth camera of every scan: "ideal" or "d435" (`jaxzms.sim.sensor`).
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
    config = clearing.ClearingConfig(max_failures=max_failures, grasps=grasps, planner=plan, push=push,
                                     sensor=sensor_by_name(sensor), seed=seed).with_gripper(gripper, physics)
    s = jobs.clear_folder(out, sc, config)
    cols = ("attempt", "objects", "target", "outcome", "type", "cleared", "lost")
    rows = [(a["attempt"] + 1, a["objects_before"], a["target"] or "-", a["failure"] if not a["success"]
             else "held", a["type"] or "-", a["cleared"] or "-", a["lost"] or "-") for a in s["attempt_rows"]]
    table(f"clearing {s['scene']}: {s['cleared']} of {s['objects']} objects cleared in {s['attempts']} "
           "attempts", cols, rows, justify="left")
    per, share, rate = s["attempts_per_cleared"], s["cleared_fraction"] or 0.0, s["success_rate"]
    rate = "-" if rate is None else f"{rate:.2f}"
    console().print(f"cleared {share:.0%} of the objects, success rate {rate}, "
                     f"{'-' if per is None else f'{per:.2f}'} attempts per cleared object (stopped: "
                     f"{s['stop_reason']}); wrote {out}/: attempts.csv clearing.png summary.json")


__all__ = ["clear", "grasp", "trial", "trial_sweep"]
