"""Grasp trials per minute: batched MJX (impl jax and warp) against C MuJoCo's rollout on all
cores, same trials.

The soda can's best LoCoMo grasps (scanned, ranked), each tried --trials-per-grasp times with
seeded pose noise: the same trials on both backends, their outcomes compared. MJX runs once to
compile (reported apart) and again to time; the C rollout uses every core.

Usage:
  python experiments/bench_trials.py --grasps 8 --trials-per-grasp 128
"""

from __future__ import annotations

import argparse
import datetime
import os
import time
from pathlib import Path

import mujoco
from _common import named_cloud
from bench_kernels import markdown_table

from jaxzms import grasping as grasp
from jaxzms.cloud.outputs import environment
from jaxzms.sim import execution as tr
from jaxzms.sim import scene_registry


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--grasps", type=int, default=8)
    ap.add_argument("--trials-per-grasp", type=int, default=128)
    ap.add_argument("--backends", nargs="+", default=["mjx", "mjx-warp"], choices=["mjx", "mjx-warp"])
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = ap.parse_args()
    env = environment()
    cfg = tr.TrialConfig()
    gs = grasp.rank_grasps(named_cloud("soda_can", 0.001), grasp.GraspConfig(), top_k=args.grasps)
    sc = scene_registry.named_scene("soda_can")
    tm = tr.build(sc, cfg)
    run = dict(config=cfg, model=tm, trials_per_grasp=args.trials_per_grasp, seed=0)
    c = tr.run_trials(sc, gs.position, gs.rotation, gs.width, **run, backend="mujoco", nthread=os.cpu_count())
    n = len(c.success)
    rows = [{"backend": f"C MuJoCo {mujoco.__version__} rollout, {os.cpu_count()} threads", "trials": n,
             "physics_s": c.wall_s, "trials_per_min": 60 * n / c.wall_s, "success": float(c.success.mean())}]
    for backend in args.backends:
        t0 = time.perf_counter()
        tr.run_trials(sc, gs.position, gs.rotation, gs.width, **run, backend=backend)
        first = time.perf_counter() - t0
        m = tr.run_trials(sc, gs.position, gs.rotation, gs.width, **run, backend=backend)
        rows.append({"backend": f"MJX impl={'warp' if backend == 'mjx-warp' else 'jax'} ({env['device']})",
                     "trials": n, "physics_s": m.wall_s, "first_call_s": first,
                     "trials_per_min": 60 * n / m.wall_s, "success": float(m.success.mean()),
                     "speed_vs_c": c.wall_s / m.wall_s, "agreement": tr.agreement(c, m)})
        print(rows[-1], flush=True)
    cols = ["backend", "trials", "physics_s", "first_call_s", "trials_per_min", "success", "speed_vs_c",
            "agreement"]
    md = markdown_table(f"Measured {datetime.date.today().isoformat()} on {env['device']} "
                        f"({env['backend']}), jax {env['jax']}; soda can, {args.grasps} LoCoMo grasps x "
                        f"{args.trials_per_grasp} trials, {len(c.sample_time)} samples of "
                        f"{cfg.sample_dt:g} s.", cols, rows)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"bench_trials_{env['device'].replace(' ', '_')}.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
