"""Beyond the thesis: how depth noise and the near cut-off change the cloud and its ZMS.

The soda can is scanned (thesis poses, 640 x 480, 1 mm voxel, rho 8 mm) with D435-like stereo
noise sigma_d = 0, 0.04, 0.08, 0.16 px (sigma_z = z^2 sigma_d / (f b)) and with the near cut-off
at the D435's 0.2 m and at the thesis's Gazebo 0.5 m. For each: points, the share of the can's
true side and top surface covered (a true-surface sample within 2 mm of a cloud point), and
|n_rho| on the can's flat top, whose analytic value is 0 away from the rim (so any |n_rho| there
is noise). The 0.5 m cut removes the views' near parts: the blind-spot lines of Fig 6.13.

Usage:
  python experiments/08_noise_and_near.py
Writes experiments/results/noise_and_near.{md,png}.
"""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from _common import save_results  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from jaxzms import Intrinsics  # noqa: E402
from jaxzms.cloud import pipeline
from jaxzms.sim import scan, scene_registry  # noqa: E402

NOISE = [0.0, 0.04, 0.08, 0.16]
NEAR = [0.2, 0.5]
CAN_R, CAN_H, CAN_XY = 0.033, 0.122, (0.4, 0.0)

if __name__ == "__main__":
    s = scene_registry.named_scene("soda_can")
    truth = s.object_surface(40000, seed=0)
    rel = truth - [CAN_XY[0], CAN_XY[1], 0.0]
    side = np.abs(np.hypot(rel[:, 0], rel[:, 1]) - CAN_R) < 1e-3
    top = np.abs(rel[:, 2] - CAN_H) < 1e-3
    lines = [
        "Soda can, 640 x 480, voxel 1 mm, rho 8 mm; coverage: share of true-surface samples within "
        "2 mm of a cloud point; top |n_rho|: points on the flat top at least 10 mm inside the rim "
        "(analytic value 0).",
        "",
        "| near (m) | noise sigma_d (px) | points | side covered | top covered | top median abs(n_rho) (mm) | top p95 (mm) |",  # noqa: E501 (a table row)
        "|---|---|---|---|---|---|---|",
    ]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for near in NEAR:
        for noise in NOISE:
            cfg = pipeline.CloudConfig(intrinsics=Intrinsics.d435(640, 480), depth_min=near, noise_px=noise,
                                        fusion="none")  # the thesis's construction, as published
            views = scan.render_views([s], cfg)
            out, _ = pipeline.run_scan_clouds(views.depth, views.poses, 0.001, 0.008, cfg, seed=1)
            n = int(out.count[0])
            pts = out.points[0][:n]
            norm = np.linalg.norm(out.zms.shift[0][:n], axis=1)
            d = cKDTree(pts).query(truth)[0] if n else np.full(len(truth), np.inf)
            prel = pts - [CAN_XY[0], CAN_XY[1], 0.0]
            on_top = (np.abs(prel[:, 2] - CAN_H) < 0.003) & (np.hypot(prel[:, 0], prel[:, 1]) < CAN_R - 0.010)
            t = norm[on_top] * 1e3
            med = f"{np.median(t):.4f}" if len(t) else "-"
            p95 = f"{np.percentile(t, 95):.4f}" if len(t) else "-"
            lines.append(
                f"| {near} | {noise} | {n:,} | {np.mean(d[side] < 0.002):.1%} | {np.mean(d[top] < 0.002):.1%} | {med} | {p95} |"  # noqa: E501 (a table row)
            )
            print(lines[-1], flush=True)
            if noise == 0.0:
                ax = axes[NEAR.index(near)]
                keep = np.abs(pts[:, 1]) < 0.05
                ax.scatter(
                    pts[keep, 0], pts[keep, 2], s=0.3, c=norm[keep] * 1e3, cmap="viridis", vmin=0, vmax=2
                )
                ax.set_title(f"near cut-off {near} m: {n:,} points")
                ax.set_xlabel("x (m)")
                ax.set_ylabel("z (m)")
                ax.set_aspect("equal")
    fig.suptitle("Soda can, side view (|y| < 50 mm), colour |n_rho| (mm, rho 8 mm)")
    save_results("noise_and_near", lines, fig)
