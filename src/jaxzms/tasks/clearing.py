"""Clutter clearing: scan -> rank -> execute the best grasp -> take away what was lifted -> let
the rest come to rest -> scan again, until the bench is empty or the grasps fail too often.

Every attempt is one grasp trial (`jaxzms.sim.execution`, C MuJoCo) in the same world that was
scanned, all objects free bodies: the grasp may push, topple or lift its neighbours, and the
world that is scanned next is the one the physics left. An object lifted with the gripper (at
least `TrialConfig.min_lift` above where it lay) is cleared; one that ends off the bench is lost.
The survivors are settled again (`worlds.settle_mujoco`) before the next scan, so every scan sees
a world at rest.

Each attempt plans through the one planner (`jaxzms.grasping.planner.plan`, every type of
`planner.types` in order, the grasps that failed since the world last changed passed over).
Where it finds no grasp left untried, the run pushes (`ClearingConfig.push`, with a type that
`takes_pushed`, `edge`, among the planner's types): a part no grasp takes where it lies is slid
to the bench's side edge (`grasping.push`, planned on the sensed cloud; `sim.pushing`, executed
by the same gripper in the same world) and the next scan finds the overhang, which the `edge`
type grasps. A push
is an attempt (counted in `attempts` and attempts per cleared object) but not a grasp attempt
(not in the success rate) and not a failure (it does not end the run by `max_failures`); at
most `max_pushes` in a row.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from typing import NamedTuple

import numpy as np

from jaxzms.cloud import pipeline
from jaxzms.grasping import push as push_plan
from jaxzms.grasping import registry
from jaxzms.grasping.config import GraspConfig
from jaxzms.grasping.planner import PlannerConfig, plan
from jaxzms.io.atomic import write_csv, write_json
from jaxzms.io.folders import staged_folder
from jaxzms.sim import drops, execution, pushing, worlds
from jaxzms.sim import scan as sim_scan
from jaxzms.sim import scene as scn
from jaxzms.sim.meshes import mesh_vertices
from jaxzms.sim.sensor import SensorConfig

ATTEMPT_COLUMNS = ("attempt", "objects_before", "success", "failure", "target", "score", "cleared", "lost",
                   "objects_after", "scan_s", "rank_s", "trial_s", "settle_s", "grasp_x_m", "grasp_y_m",
                   "grasp_z_m", "type", "quat_xyzw", "joints_pregrasp_rad", "joints_grasp_rad",
                   "joints_lift_rad")
"""Columns of attempts.csv, one row per attempt."""


@dataclasses.dataclass(frozen=True)
class ClearingConfig:
    """When a clearing run stops, and what each attempt runs.

    Attributes:
      max_failures: consecutive failed grasp attempts (grasps that cleared nothing; pushes do
        not count) that end the run (the issue's 3).
      max_attempts: attempts at most; 0: twice the objects plus max_failures.
      cloud: the scan's cloud pipeline; zms: its voxel leaf and rho.
      sensor: the depth camera of every scan (`jaxzms.sim.sensor`; each attempt's draws seeded by
        `seed` and the attempt's index).
      seed: the sensor's seed.
      grasps: the ranking's settings (the best-planned grasp is executed).
      planner: the planner (`registry.PLANNER_DEFAULTS["clear"]`: LoCoMo's antipodal pairs,
        then the `rim` type, experiment 06's bowl-rim settings, which finds the thin rims and
        edges the default misses, then `pinch`, top-down fingertip pinches for parts too thin
        for normals, then `edge`, across a flat part's thickness where it overhangs the bench's
        edge, as a push leaves it; then the retries those declare). A world where it finds
        none is pushed, or ends the run: it would be scanned again unchanged.
      trial: the grasp trial's protocol and physics.
      settle: how the survivors come to rest between attempts.
      push: push a part to the bench's edge where no type has a feasible grasp left untried
        (`grasping.push`; the grasps that failed are not tried again after it); only with a
        type among the planner's that grasps what a push leaves overhanging (`takes_pushed`).
      max_pushes: pushes in a row (with no grasp between) before the run stops as no_grasp.
      pushing: the push's script (`sim.pushing.PushConfig`).
    """

    max_failures: int = 3
    max_attempts: int = 0
    cloud: pipeline.CloudConfig = pipeline.CloudConfig()
    zms: pipeline.ZmsConfig = pipeline.ZmsConfig()
    sensor: SensorConfig = SensorConfig.ideal()
    seed: int = 0
    grasps: GraspConfig = GraspConfig()
    planner: PlannerConfig = PlannerConfig.for_command("clear")
    trial: execution.TrialConfig = execution.TrialConfig()
    settle: worlds.SettleConfig = worlds.SettleConfig()
    push: bool = True
    max_pushes: int = 2
    pushing: pushing.PushConfig = pushing.PushConfig()

    def __post_init__(self):
        if self.max_failures < 1 or self.max_attempts < 0 or self.max_pushes < 0:
            raise ValueError("ClearingConfig needs max_failures >= 1, max_attempts >= 0 and max_pushes >= 0")

    @property
    def can_push(self) -> bool:
        """Pushing is on and a planned type grasps what a push leaves overhanging."""
        return self.push and any(registry.grasp_type(t).takes_pushed for t in self.planner.types)

    def attempts_for(self, objects: int) -> int:
        return self.max_attempts or 2 * objects + self.max_failures

    def with_gripper(self, gripper, physics=None) -> ClearingConfig:
        """This clearing with one gripper for every ranking and the trial (and the trial's
        gripper physics, if given)."""
        trial = dataclasses.replace(self.trial, gripper=gripper)
        return dataclasses.replace(
            self, grasps=dataclasses.replace(self.grasps, gripper=gripper),
            trial=trial if physics is None else dataclasses.replace(trial, physics=physics))


class PickAttempt(NamedTuple):
    """One pick attempt of a clearing run: a row of attempts.csv (see `ATTEMPT_COLUMNS`; the
    grasp centre executed, base_link, NaN where none was found, or for a push, failure and
    type `PUSH`, the gripper's centre where the push began; its grasp type)."""

    attempt: int
    objects_before: int
    success: bool
    failure: str
    target: str
    score: float
    cleared: str
    lost: str
    objects_after: int
    scan_s: float
    rank_s: float
    trial_s: float
    settle_s: float
    grasp_x_m: float = math.nan
    grasp_y_m: float = math.nan
    grasp_z_m: float = math.nan
    type: str = ""
    quat_xyzw: str = ""
    joints_pregrasp_rad: str = ""
    joints_grasp_rad: str = ""
    joints_lift_rad: str = ""


class Clearing(NamedTuple):
    """A clearing run: its attempts, the objects cleared and lost, what is left, and why it
    stopped (`STOPS`)."""

    attempts: list
    cleared: list
    lost: list
    remaining: scn.Scene
    stop: str = ""


PUSH = "push"
"""The `failure` and `type` of an attempt that pushed instead of grasping."""

STOPS = ("emptied", "failures", "no_grasp", "max_attempts")
"""Why a clearing run stopped: the bench is empty, max_failures failed attempts in a row, no
feasible grasp (the world would not change), or the attempt cap."""


def on_bench(position) -> bool:
    """Whether a world position (3,) lies over the bench top and above it."""
    (x0, x1), (y0, y1) = scn.BENCH_XY
    x, y, z = (float(v) for v in position)
    return x0 <= x <= x1 and y0 <= y <= y1 and z > scn.BENCH_TOP_Z - 0.01


def mesh_centre(obj: scn.PlacedObject) -> np.ndarray:
    """(3,) world centre of `obj`'s mesh bounding box at its pose. The mesh origin may lie
    outside the mesh (an unseen part's OBJ, a bent bracket resting on its side): its height says
    nothing about where the object is."""
    v = obj.world_vertices(mesh_vertices(obj.mesh_file))
    return (v.min(0) + v.max(0)) / 2


def after_trial(scene: scn.Scene, results: execution.TrialResults, min_lift: float):
    """Split the scene's objects after trial 0: (lifted indices: the target of a successful
    trial and any object whose mesh centre ends `min_lift` above where it lay; lost indices:
    mesh centre off the bench; the survivors at their final poses)."""
    final = results.object_pose[0, -1]  # (n, 7) world
    target, success = int(results.target[0]), bool(results.success[0])
    lifted = [k for k, obj in enumerate(scene.objects)
              if (k == target and success)
              or mesh_centre(drops.settled_object(obj, final[k]))[2] - mesh_centre(obj)[2] >= min_lift]
    lost, kept = split_after(scene, final, skip=lifted)
    return lifted, lost, kept


def resettle(objects, config: worlds.SettleConfig) -> tuple:
    """The survivors at rest (C MuJoCo from their poses, anywhere over the bench; as they are
    if there are none). A pile that does not come to rest in `config.max_time` goes on as it
    ended, with a warning."""
    if not objects:
        return ()
    res = worlds.settle_mujoco(objects, config, region=scn.BENCH_XY)
    if not res.settled:
        warnings.warn(f"the survivors did not come to rest in {config.max_time:g} s (fastest "
                      f"{res.stats.max_speed_m_s * 1e3:.1f} mm/s): scanning them as they are", stacklevel=2)
    return res.objects


MIN_CLOUD_POINTS = 10
"""A scan with fewer cloud points than this has nothing to rank (the objects left lie outside
every view, or where the cloud's crops drop them, beside the robot's base): the attempt is
`no_grasp`, and the run stops."""

def ranked(cloud, config: ClearingConfig, avoid, views=None):
    """(grasps, 0 or None): the planner's grasps on the scan (`planner.plan`, passing over the
    centres in `avoid`), and the index of the one to execute, None where there is none."""
    grasps, _ = plan(np.asarray(cloud), config.grasps, config.planner, views=views, cloud_config=config.cloud,
                     avoid=avoid)
    return grasps, 0 if len(grasps.score) else None


def split_after(scene: scn.Scene, final_pose: np.ndarray, skip=()) -> tuple[list, list]:
    """(indices lost: mesh centre off the bench; the others moved to `final_pose` (n, 7)),
    objects whose index is in `skip` (those lifted) left out of both."""
    lost, kept = [], []
    for k, obj in enumerate(scene.objects):
        if k in skip:
            continue
        moved = drops.settled_object(obj, final_pose[k])
        (kept.append(moved) if on_bench(mesh_centre(moved)) else lost.append(k))
    return lost, kept


def push_once(scene: scn.Scene, index: int, cloud, config: ClearingConfig, t_scan: float, t_rank: float,
              views=None):
    """Plan a push on the scan's `cloud` and execute it; (the attempt, the next scene, names
    lost, the push's start) or None when no push is feasible. With the scan's `views`, only
    pushes whose overhang the same views would see (`push.plan_push(seen=)`)."""
    seen = None
    if views is not None:
        from jaxzms.grasping.sensing import views_see

        cc = config.cloud
        seen = lambda p: views_see(p, views.depth[0], views.poses[0], cc.intrinsics,  # noqa: E731
                                   depth_min=cc.depth_min, depth_max=cc.depth_max) > 0
    plan = push_plan.plan_push(cloud, config.grasps, arm=config.planner.arm, seen=seen)
    if plan is None:
        return None
    t2 = time.perf_counter()
    tm = execution.build(scene, config.trial)
    target = int(execution.nearest_object(tm, (np.asarray(cloud)[plan.cluster].mean(0)
                                                 + scn.BASE_IN_WORLD)[None])[0])
    res = pushing.run_push(scene, plan, config.trial, config.pushing, model=tm)
    t3 = time.perf_counter()
    lost, kept = split_after(scene, res.object_pose)
    survivors = resettle(kept, config.settle)
    t4 = time.perf_counter()
    names = [o.name for o in scene.objects]
    row = PickAttempt(index, len(scene.objects), False, PUSH, names[target], math.nan, "",
                      " ".join(names[k] for k in lost), len(survivors), t_scan, t_rank, t3 - t2, t4 - t3,
                      *map(float, plan.start), PUSH)
    return row, scn.Scene(scene.name, survivors), [names[k] for k in lost], plan.start


def attempt_once(scene: scn.Scene, index: int, config: ClearingConfig, avoid=(),
                 allow_push: bool = False) -> tuple[PickAttempt, scn.Scene, list, list, np.ndarray | None]:
    """Scan `scene`, execute its best grasp not within `planner.AVOID_RADIUS` of a centre in `avoid`
    (or, with none and `allow_push`, a push to the edge), and return (the attempt, the next
    scene, names cleared, names lost, the grasp centre or the push's start)."""
    t0 = time.perf_counter()
    views, cloud = sim_scan.scan_cloud(scene, config.cloud, config.zms, sensor=config.sensor,
                                       seed=config.seed * 1000 + index)
    t1 = time.perf_counter()
    n = len(scene.objects)
    empty = len(cloud) < MIN_CLOUD_POINTS
    if empty:  # what is left lies outside the views or the crops
        warnings.warn(f"the scan kept {len(cloud)} points of the {n} objects left (outside every view "
                      "or the cloud's crops): stopping as no_grasp", stacklevel=2)
        pick = None
    else:
        grasps, pick = ranked(cloud, config, avoid, views)
    t2 = time.perf_counter()
    if pick is None and allow_push and not empty:
        pushed = push_once(scene, index, cloud, config, t1 - t0, t2 - t1, views)
        if pushed is not None:
            row, nxt, gone, start = pushed
            return row, nxt, [], gone, start
    if pick is None:
        row = PickAttempt(index, n, False, "no_grasp", "", math.nan, "", "", n, t1 - t0, t2 - t1, 0.0, 0.0)
        return row, scene, [], [], None
    best = slice(pick, pick + 1)
    res = execution.run_trials(scene, grasps.position[best], grasps.rotation[best], grasps.width[best],
                                config.trial)
    t3 = time.perf_counter()
    lifted, lost, kept = after_trial(scene, res, config.trial.min_lift)
    survivors = resettle(kept, config.settle)
    t4 = time.perf_counter()
    names = [o.name for o in scene.objects]
    row = PickAttempt(index, n, bool(res.success[0]), str(res.failure[0]), names[int(res.target[0])],
                  float(grasps.score[pick]), " ".join(names[k] for k in lifted),
                  " ".join(names[k] for k in lost),
                  len(survivors), t1 - t0, t2 - t1, t3 - t2, t4 - t3, *map(float, grasps.position[pick]),
                  str(grasps.type[pick]), **grasps.pose_columns(pick))
    nxt = scn.Scene(scene.name, survivors)
    return row, nxt, [names[k] for k in lifted], [names[k] for k in lost], grasps.position[pick]


def clear_bench(scene: scn.Scene, config: ClearingConfig = ClearingConfig(), *,
                progress: bool = False) -> Clearing:
    """Clear `scene`'s bench (see the module docstring); stops when it is empty, after
    `max_failures` failed attempts in a row, when no feasible grasp is found (the world would
    not change), or after `attempts_for(objects)` attempts."""
    from rich.progress import Progress

    attempts, cleared, lost, avoid = [], [], [], []
    failures, pushes, stop = 0, 0, "max_attempts"
    with Progress(disable=not progress, transient=True) as bar:
        task = bar.add_task("clearing", total=len(scene.objects))
        for index in range(config.attempts_for(len(scene.objects))):
            if not scene.objects or failures >= config.max_failures:
                stop = "emptied" if not scene.objects else "failures"
                break
            may_push = config.can_push and pushes < config.max_pushes
            row, scene, got, gone, centre = attempt_once(scene, index, config, np.reshape(avoid, (-1, 3)),
                                                         allow_push=may_push)
            attempts.append(row)
            cleared += got
            lost += gone
            if row.failure == PUSH:  # not a grasp, not a failure; the grasps that failed still stand
                pushes += 1
            else:
                pushes = 0
                failures = 0 if got else failures + 1
                avoid = [] if got else [*avoid, *([] if centre is None else [centre])]
            bar.update(task, completed=len(cleared) + len(lost))
            if row.failure == "no_grasp":
                stop = "no_grasp"
                break  # nothing moved: the next scan would see the same world
        else:
            stop = "emptied" if not scene.objects else ("failures" if failures >= config.max_failures
                                                        else "max_attempts")
    return Clearing(attempts, cleared, lost, scene, stop)


def summarize_clearing(run: Clearing, initial: scn.Scene) -> dict:
    """summary.json's numbers: objects cleared (share of the initial, and percent_cleared as
    VGN / GIGA report it), success_rate (held / grasps attempted: trials judged successful over
    attempts that executed a grasp), stop_reason, attempts per cleared object (null where none
    was cleared), pushes (attempts too), failed grasp attempts (those that cleared nothing) by mode,
    every trial judged failed by mode (`trial_failures`: a trial that touched on the approach
    may still lift its object), and every attempt's row."""
    n = len(initial.objects)
    fails: dict[str, int] = {}  # attempts that cleared nothing, by the trial's outcome
    judged: dict[str, int] = {}  # every trial the protocol judged failed (some still lifted)
    for a in run.attempts:
        if not a.success and a.failure != PUSH:
            judged[a.failure] = judged.get(a.failure, 0) + 1
            if not a.cleared:
                fails[a.failure] = fails.get(a.failure, 0) + 1
    grasped = [a for a in run.attempts if a.failure not in ("no_grasp", PUSH)]  # executed a grasp
    return {"scene": initial.name, "objects": n, "attempts": len(run.attempts), "cleared": len(run.cleared),
            "grasp_attempts": len(grasped), "pushes": sum(a.failure == PUSH for a in run.attempts),
            "success_rate": sum(a.success for a in grasped) / len(grasped) if grasped else None,
            "percent_cleared": 100.0 * len(run.cleared) / n if n else None, "stop_reason": run.stop,
            "lost": len(run.lost), "remaining": len(run.remaining.objects),
            "cleared_fraction": len(run.cleared) / n if n else None,
            "attempts_per_cleared": len(run.attempts) / len(run.cleared) if run.cleared else None,
            "failures": fails, "trial_failures": judged, "cleared_names": run.cleared, "lost_names": run.lost,
            "attempt_rows": [{k: (None if isinstance(v, float) and math.isnan(v) else v)
                              for k, v in a._asdict().items()} for a in run.attempts],
            "initial_objects": [o.to_json() for o in initial.objects],
            "remaining_objects": [o.to_json() for o in run.remaining.objects]}


def plot(run: Clearing, initial: scn.Scene, path) -> None:
    """clearing.png: objects on the bench after each attempt, each attempt green (it cleared an
    object) or red, the trial's failure mode written beside those it judged failed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    xs = [a.attempt + 1 for a in run.attempts]
    left = [len(initial.objects), *(a.objects_after for a in run.attempts)]
    ax.step([0, *xs], left, where="post", color="0.4")
    for a in run.attempts:
        ax.scatter(a.attempt + 1, a.objects_after, color="tab:green" if a.cleared else "tab:red", zorder=3)
        if not a.success:
            ax.annotate(a.failure, (a.attempt + 1, a.objects_after), textcoords="offset points",
                        xytext=(4, 4), fontsize=7)
    ax.set(xlabel="attempt", ylabel="objects on the bench", title=f"clearing {initial.name}")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_clearing(out_dir, run: Clearing, initial: scn.Scene, extra: dict | None = None) -> dict:
    """attempts.csv, clearing.png and summary.json (the completion marker) as one staged folder;
    returns summary.json's document."""
    with staged_folder(out_dir) as stage:
        plot(run, initial, stage / "clearing.png")
        write_csv(stage / "attempts.csv", [{k: f"{v:.6g}" if isinstance(v, float) else v
                                            for k, v in a._asdict().items()} for a in run.attempts],
                  ATTEMPT_COLUMNS)
        summary = {**summarize_clearing(run, initial), **(extra or {})}
        write_json(stage / "summary.json", summary)
    return summary


__all__ = [
    "ATTEMPT_COLUMNS", "Clearing", "ClearingConfig", "MIN_CLOUD_POINTS", "PUSH",
    "PickAttempt", "STOPS", "push_once", "split_after",
    "after_trial", "attempt_once", "mesh_centre", "clear_bench", "on_bench", "plot", "ranked",
    "resettle", "summarize_clearing", "write_clearing"
]
