"""Sweeps judged by outcome: grasp success over LoCoMo's rho x voxel size, resumable, tidy CSV.

For each scene (scanned once, as `jaxzms scan` does) and each (voxel size, rho) of LoCoMo, the
top-k grasps are ranked on the scan's cloud and executed in physics on the true objects
(`jaxzms.sim.execution`). A *group* is one (scene, voxel size, rho): its row is written atomically
to `groups/<key>.csv` as soon as it is done, and a rerun skips groups whose file exists, so a
sweep killed at any moment (SIGKILL included) loses nothing it finished and computes nothing
twice. `results.csv` is rebuilt from the group files at the end, in the order asked for.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from pathlib import Path

from jaxzms.grasping import GraspConfig
from jaxzms.grasping.planner import PlanContext, PlannerConfig, plan
from jaxzms.kernels.checks import at_least, capacity, positive
from jaxzms.sim.execution import TrialConfig, build, run_trials
from jaxzms.sweeps import store
from jaxzms.sweeps.store import hashed_key, progress_bar
from jaxzms.tasks.trials import summarize_trials

COLUMNS = ("scene", "voxel_size_m", "radius_m", "top_k", "trials_per_grasp", "seed", "points", "feasible",
           "grasps", "trials", "success_at_1", "success_at_k", "collision", "empty", "slip", "drop",
           "mean_score", "rank_s", "physics_s", "group")


@dataclasses.dataclass(frozen=True)
class TrialGroup:
    """One (scene, LoCoMo voxel size, LoCoMo rho) of a trial sweep."""

    scene: str
    voxel_size: float
    radius: float

    @property
    def key(self) -> str:
        return hashed_key(f"{self.scene}_v{self.voxel_size * 1e3:g}mm_r{self.radius * 1e3:g}mm",
                          self.scene, f"{self.voxel_size:.9g}", f"{self.radius:.9g}")


def trial_groups(scenes, voxel_sizes, radii, *, layout: str = "drop") -> list[TrialGroup]:
    """All groups, scene slowest; 'clutter' becomes 'clutter_<layout>'."""
    from jaxzms.sim.scene_registry import scene_label

    return [TrialGroup(scene_label(s, layout), float(v), float(r))
            for s, v, r in itertools.product(scenes, voxel_sizes, radii)]


def scan_scene(name: str, sensor=None):
    """(Scene, cloud (N, 3) base_link) of a named scene, scanned with the scan's defaults through
    `sensor` (a `jaxzms.sim.sensor.SensorConfig`; None: ideal)."""
    from jaxzms.sim import scan as sim_scan
    from jaxzms.sim import scene_registry

    sc = scene_registry.named_scene(name)
    return sc, (sim_scan.scan_cloud(sc) if sensor is None else sim_scan.scan_cloud(sc, sensor=sensor))[1]


def run_trial_group(group: TrialGroup, sc, cloud, model, config: TrialConfig, *, top_k: int,
                    trials_per_grasp: int, seed: int,
                    planner: PlannerConfig = PlannerConfig.for_command("trial-sweep")) -> dict:
    """One group's row: the planner at the group's (voxel size, rho), then its top-k in physics."""
    t0 = time.perf_counter()
    gcfg = dataclasses.replace(GraspConfig(), gripper=config.gripper, voxel_size=group.voxel_size,
                               radius=group.radius, top_k=top_k)
    grasps, _ = plan(cloud, gcfg, planner, context=PlanContext(trial=config, seed=seed))
    rank_s = time.perf_counter() - t0
    row = {"scene": group.scene, "voxel_size_m": group.voxel_size, "radius_m": group.radius, "top_k": top_k,
           "trials_per_grasp": trials_per_grasp, "seed": seed, "points": len(grasps.cloud),
           "feasible": grasps.feasible, "grasps": len(grasps.score), "rank_s": rank_s, "group": group.key}
    if not len(grasps.score):
        return {**row, "trials": 0, "success_at_1": 0.0, "success_at_k": 0.0}
    res = run_trials(sc, grasps.position, grasps.rotation, grasps.width, config, model=model,
                     trials_per_grasp=trials_per_grasp, seed=seed)
    s = summarize_trials(res)
    return {**row, "trials": s["trials"], "success_at_1": s["success_at_1"],
            "success_at_k": s["success_at_k"],
            **{f: s["failures"][f] for f in ("collision", "empty", "slip", "drop")},
            "mean_score": float(grasps.score.mean()), "physics_s": res.wall_s}


_SCENE: dict = {}
"""This process's last scanned scene: name -> (scene, cloud, trial model)."""


def compute_trial_group(group: TrialGroup, config: TrialConfig, top_k: int, trials_per_grasp: int,
                        seed: int, planner: PlannerConfig = PlannerConfig.for_command("trial-sweep"),
                        sensor=None) -> dict:
    """One group's row, scanning its scene (and building its trial model) only if this process
    did not for the group before: a Ray task, and the straight sweep's step."""
    if (group.scene, sensor) not in _SCENE:
        _SCENE.clear()
        sc, cloud = scan_scene(group.scene, sensor)
        _SCENE[(group.scene, sensor)] = (sc, cloud, build(sc, config))
    sc, cloud, model = _SCENE[(group.scene, sensor)]
    return run_trial_group(group, sc, cloud, model, config, top_k=top_k, trials_per_grasp=trials_per_grasp,
                           seed=seed, planner=planner)


def _run_on_ray(spec: str, gdir: Path, pending: list[TrialGroup], task_args: tuple, bar, task) -> None:
    """The pending groups as Ray tasks, chained by scene (a worker scans a scene once for its
    groups; scenes run side by side); the driver writes each group's file as it returns."""
    from jaxzms.sweeps import ray_cluster

    ray_cluster.driver_on_cpu()
    with ray_cluster.connected(spec) as rt:
        names = dict.fromkeys(g.scene for g in pending)
        chains = {name: [g for g in pending if g.scene == name] for name in names}

        def done(_, group, row):
            store.write_group(gdir, group, [row], COLUMNS)
            bar.advance(task)

        ray_cluster.run_chains(rt, rt.remote(compute_trial_group), chains, lambda _, g: (g, *task_args), done,
                               options=ray_cluster.task_options(rt), label=lambda g: g.key)


def sweep_trials(out, todo: list[TrialGroup], *, top_k: int = 5, trials_per_grasp: int = 2, seed: int = 0,
                 config: TrialConfig = TrialConfig(), progress: bool = True, ray: str | None = None,
                 planner: PlannerConfig = PlannerConfig.for_command("trial-sweep"), sensor=None) -> dict:
    """Run every group not yet done (each scene scanned once), then rebuild results.csv.

    A group without any feasible grasp gets a row of 0 trials and success 0 (LoCoMo's failure
    is the sweep's finding there). With `ray` (`local[:N]` or a cluster's address, as `jaxzms
    sweep --ray`), the groups run as Ray tasks split by scene across the workers, retried where a
    worker dies; the files are the same. Returns {"computed", "skipped", "rows"}.
    """
    from jaxzms.sim.scene_registry import scene_names

    unknown = sorted({g.scene for g in todo} - set(scene_names()))
    if unknown:
        raise ValueError(f"unknown scene(s) {unknown}; choose from {scene_names()}")
    positive("voxel sizes", [g.voxel_size for g in todo])
    positive("radii", [g.radius for g in todo])
    capacity("top_k", top_k)
    capacity("trials_per_grasp", trials_per_grasp)
    at_least("seed", seed)
    out = Path(out)
    gdir = store.groups_folder(out)
    store.write_metadata(out, todo, {"top_k": top_k, "trials_per_grasp": trials_per_grasp, "seed": seed,
                                     "planner": dataclasses.asdict(planner),
                                     "sensor": None if sensor is None else sensor.to_json()})
    pending = [g for g in todo if not store.is_done(gdir, g)]
    task_args = (config, top_k, trials_per_grasp, seed, planner, sensor)
    with progress_bar(progress) as bar:
        task = bar.add_task("trial groups", total=len(todo), completed=len(todo) - len(pending))
        if ray is not None and pending:
            bar.update(task, description=f"trial groups on Ray ({ray})")
            _run_on_ray(ray, gdir, pending, task_args, bar, task)
        for g in pending if ray is None else ():
            bar.update(task, description=f"{g.scene} voxel {g.voxel_size * 1e3:g} mm rho "
                                         f"{g.radius * 1e3:g} mm")
            store.write_group(gdir, g, [compute_trial_group(g, *task_args)], COLUMNS)
            bar.advance(task)
    rows = store.write_results(out, todo, COLUMNS)
    return {"computed": len(pending), "skipped": len(todo) - len(pending), "rows": rows}


__all__ = [
    "COLUMNS", "TrialGroup", "compute_trial_group", "run_trial_group", "scan_scene", "sweep_trials",
    "trial_groups"
]
