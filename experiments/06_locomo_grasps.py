"""LoCoMo grasp ranking on scanned scenes (the step the thesis left for later): time and top grasps.

Each scene is scanned (thesis poses, 640 x 480, 1 mm assembly voxel, as `jaxzms scan`), then
`jaxzms.grasping.rank_grasps` voxelises it to 4 mm, computes ZMS (rho 16 mm) and normals, and ranks
antipodal candidates for a Robotiq 2F-85. Time: the first call (compile included) and the median
of warm calls of the whole ranking (voxel grid, ZMS, normals, candidates, scores, top-k).

Usage:
  python experiments/06_locomo_grasps.py [--repeats 5] [--scenes soda_can bowl mug clutter]
Writes experiments/results/locomo_grasps.{md,png} and locomo_<scene>.json.
"""

import argparse
import dataclasses
import json
import statistics
import time

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from _common import RESULTS, named_cloud, save_results  # noqa: E402

from jaxzms import grasping as grasp  # noqa: E402


def draw_boxes(ax, gs, gripper, k, colour):
    """Wireframe of the top-k grasps' finger and palm boxes."""
    edges = [(0, 1), (0, 2), (0, 4), (1, 3), (1, 5), (2, 3), (2, 6), (3, 7), (4, 5), (4, 6), (5, 7), (6, 7)]
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) / 2
    for i in range(min(k, len(gs.score))):
        for centre, size in grasp.gripper_boxes(gripper, float(gs.width[i])):
            corners = (centre + signs * size) @ gs.rotation[i].T + gs.position[i]
            for a, b in edges:
                ax.plot(
                    *zip(corners[a], corners[b]), color=colour if i == 0 else "0.4", lw=1.2 if i == 0 else 0.6
                )


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--scenes", nargs="+", default=["soda_can", "bowl", "mug", "clutter"])
    args = ap.parse_args()
    base = grasp.GraspConfig()
    # The bowl (160 mm across) fits no 85 mm stroke except at its 5 mm rim wall, which a 4 mm
    # voxel merges into one layer: it needs a finer cloud and more anchors.
    per_scene = {"bowl": dict(voxel_size=0.002, radius=0.008, num_anchors=1024)}
    cfg = base
    dev = f"{jax.devices()[0].device_kind} ({jax.default_backend()})"
    lines = [
        f"LoCoMo ranking, {base.gripper.name}, {base.partners} partners x {base.rotations} rotations "
        f"per anchor; {dev}; warm = median of {args.repeats} calls of the whole ranking.",
        "",
        "| scene | voxel (mm) | rho (mm) | anchors | scan points | ranked points | candidates | feasible (of those collision-tested) | first call (s) | warm (s) | best score | best width (mm) |",  # noqa: E501 (a table row)
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    fig = plt.figure(figsize=(5 * len(args.scenes), 5))
    for k, name in enumerate(args.scenes):
        cloud = named_cloud(name, 0.001)
        cfg = dataclasses.replace(base, **per_scene.get(name, {}))
        t0 = time.perf_counter()
        gs = grasp.rank_grasps(cloud, cfg, top_k=10, min_separation=0.01)
        first = time.perf_counter() - t0
        runs = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            gs = grasp.rank_grasps(cloud, cfg, top_k=10, min_separation=0.01)
            runs.append(time.perf_counter() - t0)
        warm = statistics.median(runs)
        best = f"{gs.score[0]:.4f}" if len(gs.score) else "-"
        width = f"{gs.width[0] * 1e3:.1f}" if len(gs.score) else "-"
        lines.append(
            f"| {name} | {cfg.voxel_size * 1e3:g} | {cfg.radius * 1e3:g} | {cfg.num_anchors} | {len(cloud):,} | {len(gs.cloud):,} | {gs.candidates:,} | {gs.feasible:,} | "  # noqa: E501 (a table row)
            f"{first:.2f} | {warm:.3f} | {best} | {width} |"
        )
        print(lines[-1], flush=True)
        (RESULTS / f"locomo_{name}.json").write_text(json.dumps(gs.to_json(cfg), indent=1) + "\n")
        ax = fig.add_subplot(1, len(args.scenes), k + 1, projection="3d")
        p = gs.cloud
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=1, c=p[:, 2], cmap="viridis")
        draw_boxes(ax, gs, cfg.gripper, 3, "red")
        ax.set_title(f"{name}: best of {gs.feasible:,} feasible (red), next 2 (grey)")
        lo, hi = p.min(0), p.max(0)
        mid, half = (lo + hi) / 2, max(hi - lo) / 2 + 0.06
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_zlim(0, 2 * half)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    save_results("locomo_grasps", lines, fig)
