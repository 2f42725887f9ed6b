"""Thesis Figures 6.10-6.12: clouds with their ZM points for rho 2, 4 and 8 mm, as PNG.

For the disk, the bowl and the gear (1 mm voxels), one column per rho: the cloud coloured by
|n_rho| (top), and a 4 mm slab through the object with the cloud in grey and its ZM points in
black (bottom; the thesis's white cloud / black ZM points). With larger rho the bowl's ZM points
sink into its concave surface and the gear's teeth and the disk's rim stand out, as in the
thesis.

Usage:
  python experiments/02_zm_figures.py
Writes experiments/results/zm_<object>.png.
"""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from _common import RESULTS, scan_cloud  # noqa: E402

import jaxzms  # noqa: E402

if __name__ == "__main__":
    RESULTS.mkdir(exist_ok=True)
    for name in ["disk", "bowl", "gear"]:
        cloud = scan_cloud(name, 0.001)
        centre = np.median(cloud, axis=0)
        slab = np.abs(cloud[:, 1] - centre[1]) < 0.002
        fig = plt.figure(figsize=(12, 7))
        for k, rho in enumerate([0.002, 0.004, 0.008]):
            rep = jaxzms.zms(cloud, rho)
            ax = fig.add_subplot(2, 3, k + 1, projection="3d")
            sc = ax.scatter(
                *cloud.T,
                s=0.3,
                c=rep.norm * 1e3,
                cmap="viridis",
                vmin=0,
                vmax=np.percentile(rep.norm, 99) * 1e3,
                depthshade=False,
            )
            ax.set_title(f"{name}: rho {rho * 1e3:g} mm (colour: |n_rho| mm)")
            ax.view_init(elev=35, azim=-60)
            ax.set_box_aspect(np.ptp(cloud, axis=0))
            ax.set_axis_off()
            fig.colorbar(sc, ax=ax, shrink=0.6)
            ax2 = fig.add_subplot(2, 3, k + 4)
            ax2.scatter(cloud[slab, 0] * 1e3, cloud[slab, 2] * 1e3, s=1, c="0.6", label="cloud")
            ax2.scatter(rep.moment[slab, 0] * 1e3, rep.moment[slab, 2] * 1e3, s=1, c="k", label="ZM points")
            ax2.set_aspect("equal")
            ax2.set_xlabel("x (mm)")
            ax2.set_ylabel("z (mm)")
            ax2.set_title(f"slab |y - y0| < 2 mm, mean |n| {rep.norm.mean() * 1e3:.3f} mm", fontsize=9)
            if k == 0:
                ax2.legend(markerscale=6, fontsize=8)
        fig.tight_layout()
        fig.savefig(RESULTS / f"zm_{name}.png", dpi=110)
        print(RESULTS / f"zm_{name}.png")
