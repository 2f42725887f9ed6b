"""Grasp trials of a GraspSet on the host: run them (`jaxzms.sim.execution`) and write their files.

    Scene + GraspSet (base_link, best first) -> jaxzms.sim.execution.run_trials -> TrialResults
      -> trials.csv (one row per trial), summary.json (success@1, success@k, failure counts,
         parameters), trials.png (success and failures by rank), trajectories.npz (replay)

Everything is written atomically (`jaxzms.io.atomic.atomic_open`): a reader sees the old file
or the whole new one.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
from pathlib import Path

import numpy as np

from jaxzms.io.atomic import atomic_open, write_csv
from jaxzms.sim import execution
from jaxzms.sim.execution import FAILURES, TrialConfig, TrialResults
from jaxzms.sim.scene import BASE_IN_WORLD, Scene

MOVED_M = 0.005
"""An object that travelled more than this from its scanned pose before the approach began was
not at rest when scanned (`attribute_first_contacts`)."""

CONTACT_PLACES = ("sensed", "unknown", "unsensed", "moved", "bench")
"""Where a first contact can lie on the sensed data (`attribute_first_contacts`)."""


def attribute_first_contacts(results: TrialResults, cloud, unknown=None, voxel: float = 0.004) -> np.ndarray:
    """(T,) where each trial's first penetrating gripper contact lay on what was sensed, so a
    failure names its cause: the unseen side, the model, or an object not at rest.

    The contact point (`first_contact_point`) is carried back, with the touched object, from
    its pose at that moment to its pose when the trial began (the scanned pose) and compared
    with the sensed data:
      'bench': the gripper met the bench;
      'moved': the object had travelled more than `MOVED_M` before the approach began;
      'sensed': within `voxel` of a cloud point (the model knew that surface);
      'unknown': inside a voxel of `unknown` (K, 3), space no view saw free (the voxels' edge
        is their grid's spacing, read from the centres: a wide scene's grid is coarser);
      'unsensed': neither (space the views saw free, or beyond them: a model error);
      '': no contact.

    Args:
      results: `run_trials`' results; cloud: (N, 3) the ranked cloud, base_link;
      unknown: (K, 3) unknown-space voxel centres (`jaxzms.grasping.unknown_space`) or None;
      voxel: the distance that counts as on a cloud point (and the unknown voxels' edge
        where fewer than two are given), m.
    """
    from scipy.spatial import cKDTree

    from jaxzms.common.rotations import quat_to_matrix

    cloud = np.asarray(cloud, float).reshape(-1, 3)
    unknown = np.zeros((0, 3)) if unknown is None else np.asarray(unknown, float).reshape(-1, 3)
    trees = [cKDTree(a) if len(a) else None for a in (cloud, unknown)]
    edge = voxel
    if len(unknown) >= 2:  # the grid's spacing: the centres' nearest-neighbour distance
        edge = float(np.median(trees[1].query(unknown, k=2)[0][:, 1]))
    start = results.phases.get("approach", (0, 0))[0]
    out = np.full(len(results.success), "", dtype=object)
    points = results.first_contact_point
    for t, what in enumerate(results.first_contact):
        if not what or points is None or not np.all(np.isfinite(points[t])):
            continue
        touched = what.split(">", 1)[1]
        if touched == "bench":
            out[t] = "bench"
            continue
        k = int(results.target[t]) if touched == "target" else int(touched.removeprefix("object_"))
        s = int(np.searchsorted(results.sample_time, results.first_contact_s[t]))
        s = min(s, len(results.sample_time) - 1)
        pose = results.object_pose[t, :, k]  # (S, 7) world
        if np.linalg.norm(pose[min(start, len(pose) - 1), :3] - pose[0, :3]) > MOVED_M:
            out[t] = "moved"
            continue
        r_now, r_0 = quat_to_matrix(pose[s, 3:]), quat_to_matrix(pose[0, 3:])
        p = r_0 @ r_now.T @ (points[t] + BASE_IN_WORLD - pose[s, :3]) + pose[0, :3] - BASE_IN_WORLD
        if trees[0] is not None and trees[0].query(p)[0] <= voxel:
            out[t] = "sensed"
        elif trees[1] is not None and trees[1].query(p, p=np.inf)[0] <= edge / 2 + 1e-9:  # in the cube
            out[t] = "unknown"
        else:
            out[t] = "unsensed"
    return out.astype(str)


REPLAY_RATE_HZ = 20.0
"""Trajectory samples kept per second in trajectories.npz."""


def run_grasp_trials(scene: Scene, grasps, config: TrialConfig = TrialConfig(), *, top_k: int | None = None,
                     backend: str = "mujoco", trials_per_grasp: int = 1, seed: int = 0,
                     pad_friction=None) -> TrialResults:
    """Execute the best `top_k` grasps of a `jaxzms.grasping.GraspSet` (all if None) in `scene`.

    See `jaxzms.sim.execution.run_trials` for the protocol, backends and outcomes.
    """
    k = len(grasps.score) if top_k is None else min(int(top_k), len(grasps.score))
    if k < 1:
        raise ValueError("the grasp set has no grasps to try")
    return execution.run_trials(scene, grasps.position[:k], grasps.rotation[:k], grasps.width[:k], config,
                                 backend=backend, trials_per_grasp=trials_per_grasp, seed=seed,
                                 pad_friction=pad_friction)


def _json_value(v):
    if isinstance(v, Path):
        return str(v)
    if isinstance(v, tuple):
        return list(v)
    return v


def config_dict(config: TrialConfig) -> dict:
    """The trial parameters as plain JSON values (gripper, physics and objects nested)."""
    return json.loads(json.dumps(dataclasses.asdict(config), default=_json_value))


def summarize_trials(results: TrialResults, *, k: int | None = None,
                     config: TrialConfig | None = None) -> dict:
    """Success rates and failure counts.

    success_at_1: mean success over the trials of the best grasp (rank 1).
    success_at_k: mean success over all trials of the best k grasps (k = all tried by default).
    any_success_at_k: whether the nominal trial (trial 0) of at least one of the best k succeeded.
    per_rank_success: success rate over the trials of each rank, best first.
    failures: trials by outcome ("none" = success), every mode listed.
    clean_success_at_1 / clean_success_rate: the same as success_at_1 / success_rate, counting
      only clean successes (no touch on the approach, no push: the stricter rate).
    approach_contacts: trials whose approach touched an object or the bench.
    failed_first_contact_in: failed trials by where their first contact lay
      (`attribute_first_contacts`), None when not attributed.
    """
    ranks = int(results.grasp.max()) + 1 if len(results.grasp) else 0
    k = ranks if k is None else min(int(k), ranks)
    succ = results.success.astype(float)
    top = results.grasp < k
    per_rank = [float(succ[results.grasp == r].mean()) for r in range(ranks)]
    nominal = top & (results.trial == 0)
    out = {
        "trials": int(len(succ)), "grasps": ranks,
        "trials_per_grasp": int(results.trial.max()) + 1 if ranks else 0,
        "k": k, "success_at_1": per_rank[0] if ranks else math.nan,
        "success_at_k": float(succ[top].mean()) if top.any() else math.nan,
        "any_success_at_k": bool(results.success[nominal].any()),
        "success_rate": float(succ.mean()) if len(succ) else math.nan,
        "per_rank_success": per_rank,
        "clean_success_at_1": float(results.clean[results.grasp == 0].mean()) if ranks else math.nan,
        "clean_success_rate": float(results.clean.mean()) if len(succ) else math.nan,
        "approach_contacts": int(np.sum(results.approach_contact)),
        "failures": {f: int(np.sum(results.failure == f)) for f in FAILURES},
        "failed_first_contact_in": None if results.first_contact_in is None else {
            c: int(np.sum(~results.success & (results.first_contact_in == c))) for c in CONTACT_PLACES},
        "backend": results.backend, "physics_s": results.wall_s, "classify_s": results.classify_s,
        "trials_per_min": 60.0 * len(succ) / results.wall_s if results.wall_s > 0 else math.nan,
        "frame": "base_link",
    }
    if config is not None:
        out["parameters"] = config_dict(config)
    return out


CSV_COLUMNS = ("rank", "trial", "score", "width_m", "success", "failure", "lift_height_m", "push_m",
               "opening_m", "target", "x", "y", "z", "approach_contact", "clean_success", "first_contact",
               "first_contact_s", "first_contact_in", "type", "quat_xyzw", "joints_pregrasp_rad",
               "joints_grasp_rad", "joints_lift_rad")


def trials_table(results: TrialResults, grasps=None) -> list[dict]:
    """One row per trial (CSV_COLUMNS): rank from 1; score, width, grasp type, the grasp's
    quaternion (x y z w, base_link) and the arm's joints at pre-grasp, grasp and lift (rad, ""
    where not arm-tested) from `grasps` if given. x, y, z: the executed grasp centre (base_link,
    with the trial's pose noise)."""
    rows = []
    for i in range(len(results.success)):
        g = int(results.grasp[i])
        p = results.grasp_position[i]
        rows.append({
            "rank": g + 1, "trial": int(results.trial[i]),
            "score": float(grasps.score[g]) if grasps is not None else math.nan,
            "width_m": float(grasps.width[g]) if grasps is not None else math.nan,
            "success": int(results.success[i]), "failure": str(results.failure[i]),
            "lift_height_m": float(results.lift_height_m[i]), "push_m": float(results.push_m[i]),
            "opening_m": float(results.opening_m[i]), "target": int(results.target[i]),
            "x": float(p[0]), "y": float(p[1]), "z": float(p[2]),
            "approach_contact": int(results.approach_contact[i]), "clean_success": int(results.clean[i]),
            "first_contact": str(results.first_contact[i]),
            "first_contact_s": float(results.first_contact_s[i]),
            "first_contact_in": "" if results.first_contact_in is None else str(results.first_contact_in[i]),
            "type": str(grasps.type[g]) if grasps is not None else "",
            **(grasps.pose_columns(g) if grasps is not None else {}),
        })
    return rows


def _plot(results: TrialResults, summary: dict):
    """Figure: success rate per rank (bars) and failure modes per rank (stacked)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 3.6))
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(1, 2)
    ranks = np.arange(1, summary["grasps"] + 1)
    ax1.bar(ranks, summary["per_rank_success"], color="tab:green")
    ax1.set_ylim(0, 1.05)
    ax1.set_xlabel("LoCoMo rank")
    ax1.set_ylabel("success rate")
    ax1.set_title(f"success@1 {summary['success_at_1']:.2f}, "
                  f"success@{summary['k']} {summary['success_at_k']:.2f}")
    bottom = np.zeros(len(ranks))
    colours = {"none": "tab:green", "collision": "tab:red", "empty": "tab:gray", "slip": "tab:orange",
               "drop": "tab:purple"}
    for f in FAILURES:
        n = np.array([np.sum((results.grasp == r - 1) & (results.failure == f)) for r in ranks], float)
        ax2.bar(ranks, n, bottom=bottom, label="success" if f == "none" else f, color=colours[f])
        bottom += n
    ax2.set_xlabel("LoCoMo rank")
    ax2.set_ylabel("trials")
    ax2.legend(fontsize=8)
    ax2.set_title(f"{summary['trials']} trials ({results.backend})")
    fig.tight_layout()
    return fig


def save_trajectories(path, results: TrialResults, scene: Scene | None = None) -> Path:
    """Per-trial replay samples at ~REPLAY_RATE_HZ (npz, atomic). World frame (base_link is world
    minus (0, 0, 1)); poses are position (m) and quaternion (w, x, y, z).

    Arrays: time (S,), gripper_pose (T, S, 7), object_pose (T, S, n_objects, 7), held (T, S),
    grasp (T,), trial (T,), failure (T,), success (T,), finger_opening is not sampled; meta: JSON
    (phases in samples of the stored rate, object names and mesh files, base_in_world).
    """
    dt = float(results.sample_time[0]) if len(results.sample_time) else 1.0
    stride = max(1, round(1.0 / (REPLAY_RATE_HZ * dt)))
    meta = {"frame": "world", "base_in_world": BASE_IN_WORLD.tolist(), "stride": stride,
            "phases": {k: [a // stride, -(-b // stride)] for k, (a, b) in results.phases.items()}}
    if scene is not None:
        meta["objects"] = [{"name": o.name, "mesh_file": str(o.mesh_file)} for o in scene.objects]
    buf = io.BytesIO()
    np.savez_compressed(
        buf, time=results.sample_time[stride - 1:: stride].astype(np.float32),
        gripper_pose=results.gripper_pose[:, stride - 1:: stride].astype(np.float32),
        object_pose=results.object_pose[:, stride - 1:: stride].astype(np.float32),
        held=results.held[:, stride - 1:: stride], grasp=results.grasp, trial=results.trial,
        failure=results.failure.astype("U16"), success=results.success, meta=json.dumps(meta))
    with atomic_open(path, "wb") as f:
        f.write(buf.getvalue())
    return Path(path)


def write_trials(out_dir, results: TrialResults, grasps=None, summary_extra: dict | None = None, *,
                 config: TrialConfig | None = None, scene: Scene | None = None, k: int | None = None) -> dict:
    """Write trials.csv, summary.json, trials.png and trajectories.npz into `out_dir` (atomic).

    Args:
      results: from `run_trials` / `run_grasp_trials`.
      grasps: the GraspSet they came from (scores and widths in the table), or None.
      summary_extra: more keys for summary.json (scene name, scan settings, ...).
      config: the TrialConfig used (its parameters go into summary.json).
      scene: the scene (object names and meshes into trajectories.npz).
      k: success@k's k (default: every grasp tried).

    Returns:
      {"trials_csv", "summary_json", "plot", "trajectories", "summary"}.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize_trials(results, k=k, config=config)
    summary.update(summary_extra or {})
    write_csv(out / "trials.csv", trials_table(results, grasps), CSV_COLUMNS, lineterminator="\n")
    with atomic_open(out / "summary.json", "w") as f:
        f.write(json.dumps(summary, indent=1, default=_json_value) + "\n")
    fig = _plot(results, summary)
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=110)
    with atomic_open(out / "trials.png", "wb") as f:
        f.write(png.getvalue())
    traj = save_trajectories(out / "trajectories.npz", results, scene)
    return {"trials_csv": out / "trials.csv", "summary_json": out / "summary.json",
            "plot": out / "trials.png", "trajectories": traj, "summary": summary}


__all__ = [
    "CONTACT_PLACES", "CSV_COLUMNS", "MOVED_M", "REPLAY_RATE_HZ", "attribute_first_contacts", "config_dict",
    "run_grasp_trials", "save_trajectories", "summarize_trials", "trials_table", "write_trials"
]
