"""Batched worlds end to end: settle W clutter worlds, one pool model, render W x 6 views in one
call, then deproject, assemble, voxelise and ZMS every world in one jitted call.

Stages, each timed on its first call (compiles included) and, for render and cloud + ZMS, warm
(median of --repeats):
  settle       W drops settled to rest: MJX (impl warp) on a GPU, C MuJoCo threads on a CPU
  pool         one MjModel with free copies of every mesh, qpos rows for W x V views
  render       every world x view in one MJX Warp call (GPU), or C MuJoCo rays (CPU)
  cloud + ZMS  `pipeline.views_to_cloud` batched over the worlds (depth stays on the device)
"poses -> cloud + ZMS" = render + cloud + ZMS, warm: the issue's target is <= 1 s for 256
worlds x 6 views at 640 x 480 on a GPU.

Usage:
  python experiments/bench_worlds.py --worlds 256                 # GPU: MJX settle, Warp render
  python experiments/bench_worlds.py --quick                      # CPU smoke run, a few seconds
  python experiments/bench_worlds.py --worlds 8 --settle mujoco --renderer mujoco
Writes experiments/results/bench_worlds_<backend>_<device>.md (and prints it).
"""

from __future__ import annotations

import argparse
import datetime
import statistics
import sys
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
from jaxzms import Intrinsics  # noqa: E402
from jaxzms.cloud import pipeline
from jaxzms.cloud.outputs import environment  # noqa: E402
from jaxzms.sim import pool as sim_pool  # noqa: E402
from jaxzms.sim import render, scan_poses, settle_mjx, worlds


def table(caption: str, cols: list[str], rows: list[dict]) -> str:
    """A markdown table (floats to 4 significant digits) under a caption line."""
    cell = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)  # noqa: E731
    lines = [caption, "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(cell(r.get(c, "")) for c in cols) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def timed(fn, *args, **kw):
    """(result, seconds) of fn(*args, **kw), device work included."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args, **kw))
    return out, time.perf_counter() - t0


def settle(args, config: worlds.SettleConfig):
    """(scenes, seconds, backend) of --worlds settled worlds."""
    backend = args.settle
    if backend == "auto":
        backend = "mjx" if jax.default_backend() == "gpu" else "mujoco"
    seeds = range(args.seed, args.seed + args.worlds)
    t0 = time.perf_counter()
    if backend == "mjx":
        try:
            scenes = settle_mjx.drop_clutters_mjx(args.objects, seeds, config=config)
            return scenes, time.perf_counter() - t0, f"mjx-{settle_mjx.default_impl()}"
        except Exception as err:  # report it, then time the rest on C-settled worlds
            print(f"MJX settling failed ({type(err).__name__}: {err}); settling in C MuJoCo instead",
                  flush=True)
            backend, t0 = "mujoco, after MJX failed", time.perf_counter()
    scenes = worlds.drop_clutters(args.objects, seeds, config=config)
    return scenes, time.perf_counter() - t0, backend


def render_fn(args, pool, scenes, arm, k):
    """(a function of no arguments -> (W * V, H, W) depth (on the device for Warp), renderer)."""
    renderer = args.renderer
    if renderer == "auto":
        renderer = "warp" if render.warp_available() and jax.default_backend() == "gpu" else "mujoco"
    if renderer == "warp":
        rows = sim_pool.pool_rows(pool, scenes, arm)
        fn = render.warp_depth_fn(pool.model, k, len(rows))
        return (lambda: fn(rows)), renderer
    return (lambda: sim_pool.render_pool(pool, scenes, arm, k).reshape(-1, k.height, k.width)), renderer


def run(args) -> tuple[list[dict], dict]:
    """Every stage's row, and facts for the caption."""
    w, h = map(int, args.resolution.split("x"))
    k = Intrinsics.d435(w, h)
    cfg = pipeline.CloudConfig(intrinsics=k)
    config = worlds.SettleConfig()
    scenes, settle_s, settle_backend = settle(args, config)
    arm = scan_poses.THESIS_VIEWS
    t0 = time.perf_counter()
    pool = sim_pool.pool_model(scenes)
    rows = sim_pool.pool_rows(pool, scenes, arm)
    pool_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    draw, renderer = render_fn(args, pool, scenes, arm, k)  # Warp: its model and render context
    depth = jax.block_until_ready(draw())
    render_first = time.perf_counter() - t1
    render_warm = statistics.median(timed(draw)[1] for _ in range(args.repeats))
    depth = jax.numpy.asarray(depth).reshape(len(scenes), len(arm), h, w)
    poses = np.broadcast_to(render.camera_poses(pool.model, rows[: len(arm)]), (len(scenes), len(arm), 4, 4))
    res, info = pipeline.run_scan_clouds(np.asarray(depth), poses, args.voxel_size, args.radius, cfg)
    call = (depth, jax.numpy.asarray(poses, np.float32), np.float32(args.voxel_size), np.float32(args.radius),
            jax.random.split(jax.random.PRNGKey(0), len(scenes)))
    fn, _ = pipeline.compiled_pipeline(cfg, info.capacities.max_points, info.capacities.cell_capacity, call)
    cloud_warm = statistics.median(timed(fn, *call)[1] for _ in range(args.repeats))
    stats = [s.settle for s in scenes]
    out = [
        {"stage": f"settle ({settle_backend})", "first_s": settle_s,
         "note": f"{np.mean([s.attempts for s in stats]):.2f} drops/world, max penetration "
                 f"{max(s.max_penetration_m for s in stats) * 1e3:.3f} mm, max speed "
                 f"{max(s.max_speed_m_s for s in stats) * 1e3:.3f} mm/s"},
        {"stage": "pool model + qpos", "first_s": pool_s, "note": f"{len(pool.slots)} slots, nq {pool.nq}"},
        {"stage": f"render ({renderer}, one call)", "first_s": render_first, "warm_s": render_warm,
         "note": f"{len(rows)} frames, {len(rows) / render_warm:,.0f} frames/s warm"},
        {"stage": "cloud + ZMS", "first_s": info.compile_s + info.run_s, "warm_s": cloud_warm,
         "note": f"mean {float(np.mean(res.count)):,.0f} points/world"},
        {"stage": "poses -> cloud + ZMS", "warm_s": render_warm + cloud_warm,
         "note": "target <= 1 s at 256 x 6 x 640x480 on a GPU"},
    ]
    return out, {"renderer": renderer, "frames": len(rows)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worlds", type=int, default=256)
    ap.add_argument("--objects", type=int, default=15)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--resolution", default="640x480")
    ap.add_argument("--voxel-size", type=float, default=0.001)
    ap.add_argument("--radius", type=float, default=0.008)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--settle", default="auto", choices=["auto", "mujoco", "mjx"])
    ap.add_argument("--renderer", default="auto", choices=["auto", "mujoco", "warp"])
    ap.add_argument("--quick", action="store_true",
                    help="CPU smoke run: 2 worlds of 4 objects at 424x240, C MuJoCo settle and rays")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = ap.parse_args()
    if args.quick:
        args.worlds, args.objects, args.resolution, args.repeats = 2, 4, "424x240", 1
        args.settle, args.renderer, args.voxel_size, args.radius = "mujoco", "mujoco", 0.004, 0.012
    env = environment()
    rows, facts = run(args)
    caption = (f"Measured {datetime.date.today().isoformat()} on {env['device']} ({env['backend']}), jax "
               f"{env['jax']}; {args.worlds} worlds x {args.objects} objects, 6 views at {args.resolution} "
               f"({facts['frames']} frames), voxel {args.voxel_size * 1e3:g} mm, "
               f"rho {args.radius * 1e3:g} mm.")
    md = table(caption, ["stage", "first_s", "warm_s", "note"], rows)
    if not args.quick:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / f"bench_worlds_{env['backend']}_{env['device'].replace(' ', '_')}.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
