"""Thesis Table 6.2: scan time and points, single object and 15-object clutter, voxel 1-7 mm.

A "scan" here is what the thesis timed in Gazebo: six depth views of the scene and their
assembly into one voxelised cloud (plus, here, its ZMS at rho = 4 x leaf). Rendering (C MuJoCo
rays on one CPU thread) and the batched JAX pipeline are timed apart; pipeline times are the
median of warm runs, with the first call's compile shown apart.

Usage:
  python experiments/07_scan_time.py [--repeats 3]
Writes experiments/results/scan_time.md.
"""

import argparse
import statistics
import time

import jax
from _common import save_results

from jaxzms import Intrinsics
from jaxzms.cloud import pipeline
from jaxzms.sim import scan, scene_registry

LEAVES_MM = [1, 2, 4, 5, 7]
THESIS = {  # Table 6.2: time (s) and points per leaf
    "soda_can": {"time": 137, "points": {1: 47390, 2: 14000, 4: 3700, 5: 2420, 7: 1200}},
    "clutter": {"time": (115, 123), "points": {1: 594800, 2: 153400, 4: 36680, 5: 21300, 7: 13370}},
}

if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    cfg = pipeline.CloudConfig(intrinsics=Intrinsics.d435(640, 480))
    dev = f"{jax.devices()[0].device_kind} ({jax.default_backend()})"
    lines = [
        f"Scan time (six 640 x 480 views -> voxelised cloud + ZMS at rho = 4 x leaf), {dev}; the thesis: "
        "Gazebo + PCL on a dual-core i5 (Table 6.2).",
        "",
        "| scene | leaf (mm) | points | thesis points | render (s) | pipeline compile (s) | pipeline warm (s) | scan total warm (s) | thesis scan (s) | speed-up |",  # noqa: E501 (a table row)
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, ref in THESIS.items():
        s = scene_registry.named_scene(name, layout="grid")
        t0 = time.perf_counter()
        views = scan.render_views([s], cfg)
        render = time.perf_counter() - t0
        for leaf in LEAVES_MM:
            out, caps = pipeline.run_scan_clouds(views.depth, views.poses, leaf / 1000, 4 * leaf / 1000, cfg)
            runs = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                pipeline.run_scan_clouds(
                    views.depth,
                    views.poses,
                    leaf / 1000,
                    4 * leaf / 1000,
                    cfg,
                    max_points=caps.capacities.max_points,
                    cell_capacity=caps.capacities.cell_capacity,
                )
                runs.append(time.perf_counter() - t0)
            warm = statistics.median(runs)
            total = render + warm
            thesis_t = ref["time"]
            t_mid = sum(thesis_t) / 2 if isinstance(thesis_t, tuple) else thesis_t
            t_txt = f"{thesis_t[0]}-{thesis_t[1]}" if isinstance(thesis_t, tuple) else str(thesis_t)
            lines.append(
                f"| {name} | {leaf} | {int(out.count[0]):,} | {ref['points'][leaf]:,} | {render:.2f} | "
                f"{caps.compile_s:.2f} | {warm:.3f} | {total:.2f} | {t_txt} | {t_mid / total:,.0f}x |"
            )
            print(lines[-1], flush=True)
    save_results("scan_time", lines)
