"""Thesis Figures 6.10-6.12: clouds with their ZM points for rho 2, 4 and 8 mm, as PNG.

For the disk, the bowl and the gear (1 mm voxels): the cloud in grey and its ZM points in black,
one panel per rho. With larger rho the bowl's ZM points sink into its concave surface and the
gear's teeth and the disk's rim stand out, as in the thesis.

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
        fig = plt.figure(figsize=(12, 4))
        for k, rho in enumerate([0.002, 0.004, 0.008]):
            rep = jaxzms.zms(cloud, rho)
            ax = fig.add_subplot(1, 3, k + 1, projection="3d")
            ax.scatter(*cloud.T, s=0.2, c="0.7", depthshade=False)
            ax.scatter(*rep.moment.T, s=0.2, c=rep.norm, cmap="inferno_r", depthshade=False)
            ax.set_title(f"{name}: rho {rho * 1e3:g} mm, mean |n| {rep.norm.mean() * 1e3:.3f} mm")
            ax.view_init(elev=35, azim=-60)
            ax.set_box_aspect(np.ptp(cloud, axis=0))
            ax.set_axis_off()
        fig.tight_layout()
        fig.savefig(RESULTS / f"zm_{name}.png", dpi=110)
        print(RESULTS / f"zm_{name}.png")
