"""Time the scan pipeline (depth -> cloud -> voxels -> ZMS) over batches of clutter worlds.

Rendering (C MuJoCo rays on one host CPU thread, or the MJX Warp renderer) is timed apart; the
JAX pipeline runs in
one batched call over worlds and views, compile timed apart, median of --repeats runs.

Usage:
  python experiments/bench_scan.py --worlds 1 64 [--resolution 640x480] [--repeats 10]
Writes experiments/results/bench_scan_<backend>_<device>.{json,md}.
"""

from __future__ import annotations

import argparse
import datetime
import json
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
from jaxzms.sim import scan, scene_registry  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worlds", type=int, nargs="+", default=[1, 8])
    ap.add_argument("--resolution", default="640x480")
    ap.add_argument("--voxel-size", type=float, default=0.001)
    ap.add_argument("--radius", type=float, default=0.008)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--renderer", default="mujoco", choices=["mujoco", "warp", "auto"])
    ap.add_argument("--render-worlds", type=int, default=None,
                    help="render only this many distinct clutter worlds and tile them to each batch "
                         "(the pipeline's time does not depend on which layouts it gets)")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = ap.parse_args()
    w, h = map(int, args.resolution.split("x"))
    cfg = pipeline.CloudConfig(intrinsics=Intrinsics.d435(w, h))
    env = environment()
    rows = []
    biggest = max(args.worlds)
    distinct = min(args.render_worlds or biggest, biggest)
    t0 = time.perf_counter()
    views = scan.render_views(
        scene_registry.clutter(15, range(distinct), "grid"), cfg, renderer=args.renderer
    )
    render_s = time.perf_counter() - t0
    if distinct < biggest:  # tile the rendered worlds to the biggest batch
        reps = -(-biggest // distinct)
        views.depth = np.concatenate([views.depth] * reps)[:biggest]
        views.poses = np.concatenate([views.poses] * reps)[:biggest]
    for b in args.worlds:
        depth, poses = views.depth[:b], views.poses[:b]
        out, caps = pipeline.run_scan_clouds(depth, poses, args.voxel_size, args.radius, cfg)
        fn, _ = pipeline.compiled_pipeline(
            cfg,
            caps.capacities.max_points,
            caps.capacities.cell_capacity,
            (
                depth,
                poses,
                np.float32(args.voxel_size),
                np.float32(args.radius),
                jax.random.split(jax.random.PRNGKey(0), b),
            ),
        )
        dev = jax.device_put(
            (
                depth,
                poses,
                np.float32(args.voxel_size),
                np.float32(args.radius),
                jax.random.split(jax.random.PRNGKey(0), b),
            )
        )
        times = []
        for _ in range(args.repeats):
            t1 = time.perf_counter()
            jax.block_until_ready(fn(*dev))
            times.append(time.perf_counter() - t1)
        med = statistics.median(times)
        row = {
            "worlds": b,
            "views": int(depth.shape[1]),
            "resolution": args.resolution,
            "depth_pixels": int(depth[..., 0, 0].size * w * h),
            "mean_points": float(out.count.mean()),
            "max_points_cap": caps.capacities.max_points,
            "cell_capacity": caps.capacities.cell_capacity,
            "compile_s": caps.compile_s,
            "pipeline_median_s": med,
            "frames_per_s": b * depth.shape[1] / med,
            "renderer": scan.choose_renderer(args.renderer),
            "distinct_worlds": min(b, distinct),
            "render_s_per_world": render_s / distinct,
        }
        rows.append(row)
        print(row, flush=True)
    stamp = datetime.date.today().isoformat()
    tag = f"{env['backend']}_{env['device'].replace(' ', '_')}"
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"bench_scan_{tag}.json").write_text(
        json.dumps({"date": stamp, "environment": env, "rows": rows}, indent=2)
    )
    cols = list(rows[0])
    md = [
        f"Measured {stamp} on {env['device']} ({env['backend']}), jax {env['jax']}; voxel {args.voxel_size * 1e3:g} mm, "  # noqa: E501 (a table row)
        f"rho {args.radius * 1e3:g} mm; pipeline = deproject, crop, 0.5 mm view voxels, assembly, crop, voxel, ZMS.",  # noqa: E501 (a table row)
        "",
        "| " + " | ".join(cols) + " |",
        "|" + "---|" * len(cols),
    ]
    md += [
        "| " + " | ".join(f"{r[c]:.4g}" if isinstance(r[c], float) else str(r[c]) for c in cols) + " |"
        for r in rows
    ]
    (args.out / f"bench_scan_{tag}.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
