"""Thesis Table 6.3: the ZMS vector at one edge point of the door handle for rho 2, 4, 8 mm.

The thesis picked a point on a highly curved edge by hand; here it is the cloud point farthest
along +x (the rounded end of the lever), printed with its ZMS vector beside the thesis's
lengths. Longer vectors with larger rho is the finding to reproduce.

Usage:
  python experiments/03_door_handle_edge.py
Writes experiments/results/door_handle_edge.md.
"""

import numpy as np
from _common import named_cloud, save_results

import jaxzms

THESIS = {0.002: 6.93e-4, 0.004: 1.243e-3, 0.008: 2.329e-3}

if __name__ == "__main__":
    cloud = named_cloud("door_handle", 0.001)
    index = int(np.argmax(cloud[:, 0]))
    lines = [
        f"Door handle, 1 mm voxels, {len(cloud):,} points; edge point {index} at "
        f"{np.round(cloud[index], 4).tolist()} m (base_link).",
        "",
        "| rho (mm) | n_rho x (m) | n_rho y (m) | n_rho z (m) | length, jaxzms (m) | length, thesis (m) |",
        "|---|---|---|---|---|---|",
    ]
    for rho, thesis in THESIS.items():
        rep = jaxzms.zms(cloud, rho)
        v = rep.shift[index]
        lines.append(
            f"| {rho * 1e3:g} | {v[0]:.3e} | {v[1]:.3e} | {v[2]:.3e} | {np.linalg.norm(v):.3e} | {thesis:.3e} |"  # noqa: E501 (a table row)
        )
    save_results("door_handle_edge", lines)
