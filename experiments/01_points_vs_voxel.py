"""Thesis Table 6.1 / 6.2: points in the assembled cloud against the voxel leaf, beside the thesis.

Scans the cups (mug), cubes (two_cubes), single object (soda can) and 15-object clutter scenes
once, then voxelises each assembled cloud at every leaf (one batched call per scene), and prints
the counts beside the thesis's. The trend (points fall roughly as 1 / leaf^2 on surfaces) is
what must reappear; absolute counts differ because the thesis's Gazebo camera, objects and poses
differ from ours (640 x 480 here).

Usage:
  python experiments/01_points_vs_voxel.py [--resolution 1280x720]
Writes experiments/results/points_vs_voxel.{csv,md,png}.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
from jaxzms import Intrinsics  # noqa: E402
from jaxzms.cloud import pipeline
from jaxzms.sim import scan, scene_registry  # noqa: E402

LEAVES_MM = [0.5, 1, 2, 4, 5, 7]
THESIS = {  # Table 6.1 (0.5, 1, 5 mm) and Table 6.2 (1, 2, 4, 5, 7 mm)
    "mug": {0.5: 163108, 1: 99390, 5: 5704},
    "two_cubes": {0.5: 105869, 1: 56765, 5: 2508},
    "clutter": {0.5: 687331, 1: 432219, 5: 19547},
    "clutter (Table 6.2)": {1: 594800, 2: 153400, 4: 36680, 5: 21300, 7: 13370},
    "soda_can": {1: 47390, 2: 14000, 4: 3700, 5: 2420, 7: 1200},
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--resolution", default="640x480")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = ap.parse_args()
    w, h = map(int, args.resolution.split("x"))
    cfg = pipeline.CloudConfig(intrinsics=Intrinsics.d435(w, h))
    rows = {}
    for name in ["mug", "two_cubes", "soda_can", "clutter"]:
        s = scene_registry.named_scene(name, layout="grid")
        views = scan.render_views([s], cfg)
        counts = []
        for leaf in LEAVES_MM:
            out, _ = pipeline.run_scan_clouds(views.depth, views.poses, leaf / 1000, 4 * leaf / 1000, cfg)
            counts.append(int(out.count[0]))
        rows[name] = counts
        print(name, counts, flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    lines = ["scene,source," + ",".join(f"{v}mm" for v in LEAVES_MM)]
    md = [
        f"Points after the assembly voxel grid ({args.resolution}, thesis poses); thesis values beside.",
        "",
        "| scene | source | " + " | ".join(f"{v} mm" for v in LEAVES_MM) + " |",
        "|---|---|" + "---|" * len(LEAVES_MM),
    ]
    for name, counts in rows.items():
        lines.append(f"{name},jaxzms," + ",".join(map(str, counts)))
        md.append(f"| {name} | jaxzms | " + " | ".join(f"{c:,}" for c in counts) + " |")
        for tname, tvals in THESIS.items():
            if tname.split(" ")[0] == name:
                lines.append(f"{tname},thesis," + ",".join(str(tvals.get(v, "")) for v in LEAVES_MM))
                md.append(
                    f"| {tname} | thesis | "
                    + " | ".join(f"{tvals[v]:,}" if v in tvals else "" for v in LEAVES_MM)
                    + " |"
                )
    (args.out / "points_vs_voxel.csv").write_text("\n".join(lines) + "\n")
    (args.out / "points_vs_voxel.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for k, (name, counts) in enumerate(rows.items()):
        ax.loglog(LEAVES_MM, counts, "o-", color=f"C{k}", label=f"{name} (jaxzms)")
        for tname, tvals in THESIS.items():
            if tname.split(" ")[0] == name:
                xs = sorted(tvals)
                ax.loglog(xs, [tvals[x] for x in xs], "x--", color=f"C{k}", label=f"{tname} (thesis)")
    ax.set_xlabel("voxel leaf (mm)")
    ax.set_ylabel("points after assembly voxel grid")
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.out / "points_vs_voxel.png", dpi=120)


if __name__ == "__main__":
    main()
