"""Grasp trials: LoCoMo's top grasps executed in MuJoCo (C rollout), success by rank; MJX check.

Each scene is scanned (thesis poses, 640 x 480, 1 mm assembly voxel), ranked by LoCoMo for a
Robotiq 2F-85 (`jaxzms.grasping.rank_grasps`, top-k with 1 cm separation; the big bowl with its
rim settings), and each of the top-k grasps is tried `--trials` times with the default
`TrialConfig` protocol (trial 0 nominal, the others with +-2 mm / 2 degree pose noise).
Throughput: trials per minute of the C rollout (physics wall time) on every core and on one
thread, and per CPU-minute of the process (robust to other load on a shared machine).
Agreement: `--mjx-trials` of the same trials rerun with MJX (impl="jax"), outcomes compared.

Usage:
  python experiments/09_grasp_trials.py [--scenes soda_can cube mug bowl] [--top-k 5] [--trials 10]
      [--mjx-trials 0]
Writes experiments/results/trials.md and results/trials_<scene>/ (trials.csv,
summary.json, trials.png, trajectories.npz).
"""

import argparse
import dataclasses
import os
import time

import jax
import mujoco  # noqa: E402
import numpy as np
from _common import RESULTS, named_cloud, save_results  # noqa: E402

from jaxzms import grasping as grasp  # noqa: E402
from jaxzms.sim import execution as tr  # noqa: E402
from jaxzms.sim import scene_registry  # noqa: E402
from jaxzms.sim.trial_world import PART_OBJECT  # noqa: E402
from jaxzms.tasks import trials

PER_SCENE = {"bowl": dict(voxel_size=0.002, radius=0.008, num_anchors=1024)}
"""The big bowl fits no 85 mm stroke except at its 5 mm rim (as experiments/06)."""


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", nargs="+", default=["soda_can", "cube", "mug", "bowl"])
    ap.add_argument("--top-k", type=int, default=5)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--mjx-trials", type=int, default=0, help="trials per scene rerun on MJX (0: none)")
    args = ap.parse_args()
    cfg = tr.TrialConfig()
    cores = os.cpu_count()
    lines = [f"Grasp trials, {cfg.gripper.name}, grip {cfg.physics.grip_force:g} N, pad friction "
             f"{cfg.physics.pad_friction:g}, {args.top_k} LoCoMo grasps x {args.trials} trials per scene "
             f"(trial 0 nominal, then +-{cfg.position_noise * 1e3:g} mm / {cfg.rotation_noise_deg:g} deg noise); "  # noqa: E501 (a table row)
             f"C MuJoCo {mujoco.__version__} rollout on {cores} threads; JAX {jax.__version__} "
             f"({jax.default_backend()}).", "",
             "| scene | mass (kg) | convex parts | success@1 (rank-1 trials) | success@k | nominal successes | failures (collision / empty / slip / drop) | trials/min (all cores) | trials/min (1 thread) | trials per CPU-min | MJX agreement |",  # noqa: E501 (a table row)
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name in args.scenes:
        gcfg = dataclasses.replace(grasp.GraspConfig(), **PER_SCENE.get(name, {}))
        cloud = named_cloud(name, 0.001)
        gs = grasp.rank_grasps(cloud, gcfg, top_k=args.top_k, min_separation=0.01)
        sc = scene_registry.named_scene(name)
        t0 = time.perf_counter()
        tm = tr.build(sc, cfg)
        build_s = time.perf_counter() - t0
        r = trials.run_grasp_trials(sc, gs, cfg, trials_per_grasp=args.trials)
        c0 = time.process_time()
        r1 = tr.run_trials(sc, gs.position, gs.rotation, gs.width, cfg, trials_per_grasp=args.trials,
                           model=tm, nthread=1)
        cpu_min = (time.process_time() - c0) / 60
        if not (r1.failure == r.failure).all():  # each trial is independent: threads must not matter
            print(f"{name}: outcomes differ between {cores} threads and 1 thread")
        out = trials.write_trials(RESULTS / f"trials_{name}", r, gs, {"scene": name, "grasp_config": {
            k: v for k, v in dataclasses.asdict(gcfg).items() if k != "gripper"}}, config=cfg, scene=sc)
        s = out["summary"]
        agree = "-"
        if args.mjx_trials > 0:
            n = min(args.mjx_trials, len(r.failure))
            k = -(-n // args.trials)
            rm = tr.run_trials(sc, gs.position[:k], gs.rotation[:k], gs.width[:k], cfg, backend="mjx",
                               trials_per_grasp=args.trials, model=tm)
            m = len(rm.failure)
            same = float(np.mean(rm.failure == r.failure[:m]))
            agree = f"{same:.2f} of {m} (MJX {rm.wall_s:.0f} s incl. compile)"
        f = s["failures"]
        nominal = int(r.success[r.trial == 0].sum())
        lines.append(
            f"| {name} | {tm.object_mass[0]:.3f} | {int(np.sum(tm.geom_part == PART_OBJECT))} | "
            f"{s['success_at_1']:.2f} ({args.trials}) | {s['success_at_k']:.2f} ({len(r.failure)}) | "
            f"{nominal} of {len(gs.score)} | {f['collision']} / {f['empty']} / {f['slip']} / {f['drop']} | "
            f"{60 * len(r.failure) / r.wall_s:,.0f} | {60 * len(r1.failure) / r1.wall_s:,.0f} | "
            f"{len(r1.failure) / cpu_min:,.0f} | {agree} |")
        print(lines[-1], flush=True)
    lines += ["", f"Load average at the end: {os.getloadavg()[0]:.1f} on {cores} cores (wall rates drop when the "  # noqa: E501 (a table row)
              "machine is shared; the CPU-minute rate does not)."]
    save_results("grasp_trials", lines)
