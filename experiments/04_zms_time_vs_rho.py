"""Thesis Table 6.4: ZMS time against rho (1-32 mm) on the clutter and the bowl at voxel 4 mm.

Times are medians of warm runs of the jitted kernel (compile apart), beside the thesis's
Python loop over a PCL octree and the speed-up.

Usage:
  python experiments/04_zms_time_vs_rho.py [--repeats 5]
Writes experiments/results/zms_time_vs_rho.md.
"""

import argparse
import statistics
import time

import jax
from _common import named_cloud, save_results

import jaxzms

THESIS_S = {"clutter": {1: 11.3, 4: 12.8, 8: 18.8, 16: 44.8, 32: 137.0},
            "bowl": {1: 1.1, 4: 1.4, 8: 1.9, 16: 5.3, 32: 16.8}}

if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    fn = jax.jit(jaxzms.zero_moment_shift, static_argnames="cell_capacity")
    lines = [
        f"ZMS time, voxel 4 mm clouds, {jax.devices()[0].device_kind} ({jax.default_backend()}), median of "
        f"{args.repeats} warm runs; the thesis: Python loop over a PCL octree, dual-core i5.",
        "",
        "| scene | points | rho (mm) | first-call extra, compile (s; 0: cached) | jaxzms (s) | thesis (s) | speed-up |",  # noqa: E501 (a table row)
        "|---|---|---|---|---|---|---|",
    ]
    for name in ["clutter", "bowl"]:
        cloud = named_cloud(name, 0.004)
        for rho_mm, thesis in THESIS_S[name].items():
            cap = jaxzms.zms(cloud, rho_mm / 1000).cell_capacity
            t0 = time.perf_counter()
            jax.block_until_ready(fn(cloud, rho_mm / 1000, cell_capacity=cap))
            first = time.perf_counter() - t0
            runs = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                jax.block_until_ready(fn(cloud, rho_mm / 1000, cell_capacity=cap))
                runs.append(time.perf_counter() - t0)
            med = statistics.median(runs)
            lines.append(
                f"| {name} | {len(cloud):,} | {rho_mm} | {max(0.0, first - med):.2f} | {med:.4f} | {thesis} | {thesis / med:,.0f}x |"  # noqa: E501 (a table row)
            )
            print(lines[-1], flush=True)
    save_results("zms_time_vs_rho", lines)
