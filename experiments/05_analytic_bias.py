"""Where does voxelisation bias the ZMS? |n_rho| against its analytic value on spheres and cylinders.

For a surface with principal curvatures k1, k2 the ZM of the ball's patch sits (k1 + k2) rho^2 / 8
off the point: rho^2 / (4 R) on a sphere (exact, the centroid of a spherical cap) and, to leading
order, rho^2 / (8 R) on a cylinder. Dense even samples (0.25 mm) of spheres R = 25, 50, 100 mm
and a cylinder R = 33 mm (the can) are voxelised at 0.5-7 mm; the median |n_rho| over points away
from the cylinder's ends is divided by the analytic value, per rho and leaf (rho / leaf <= 16).

Usage:
  python experiments/05_analytic_bias.py
Writes experiments/results/analytic_bias.{csv,md,png}.
"""

import numpy as np
from _common import RESULTS

import jaxzms
from jaxzms.cloud import shapes

LEAVES = [0.0005, 0.001, 0.002, 0.004, 0.007]
RADII = [0.002, 0.004, 0.008, 0.016, 0.032]


def even_cylinder(radius, height, spacing):
    """An even (lattice) sample of a cylinder's side, z from 0 to height."""
    n_theta = int(2 * np.pi * radius / spacing)
    theta = np.arange(n_theta) * 2 * np.pi / n_theta
    z = np.arange(0, height, spacing)
    t, zz = np.meshgrid(theta, z)
    return np.column_stack([radius * np.cos(t).ravel(), radius * np.sin(t).ravel(), zz.ravel()]).astype(
        np.float32
    )


def main():
    rows = []
    surfaces = [
        (
            f"sphere R={r * 1e3:g} mm",
            shapes.fibonacci_sphere(int(4 * np.pi * r**2 / 0.00025**2), r),
            lambda rho, r=r: rho**2 / (4 * r),
            None,
        )
        for r in (0.025, 0.05, 0.1)
    ]
    cyl = even_cylinder(0.033, 0.2, 0.00025)
    surfaces.append(("cylinder R=33 mm", cyl, lambda rho: rho**2 / (8 * 0.033), cyl))
    for name, pts, analytic, raw in surfaces:
        for leaf in LEAVES:
            cloud = jaxzms.voxel(pts, leaf)
            for rho in RADII:
                if name.startswith("sphere") and rho > 0.5 * float(name.split("=")[1].split()[0]) / 1000:
                    continue  # a ball this big is no longer a local feature of the sphere
                if rho / leaf > 16:
                    continue  # > ~800 points per ball: long on a CPU, and far from the bias regime
                rep = jaxzms.zms(cloud, rho)
                keep = np.ones(len(cloud), bool)
                if raw is not None:  # away from the open ends of the cylinder
                    keep = (cloud[:, 2] > rho + leaf) & (cloud[:, 2] < 0.2 - rho - leaf)
                ratio = float(np.median(rep.norm[keep]) / analytic(rho))
                rows.append((name, leaf, rho, int(keep.sum()), float(rep.count[keep].mean()), ratio))
                print(rows[-1], flush=True)
    RESULTS.mkdir(exist_ok=True)
    with open(RESULTS / "analytic_bias.csv", "w") as f:
        f.write("surface,leaf_m,rho_m,points,ball_mean,median_norm_over_analytic\n")
        f.writelines(f"{a},{b},{c},{d},{e:.1f},{g:.4f}\n" for a, b, c, d, e, g in rows)
    md = ["Median |n_rho| / analytic value (1 = unbiased), by leaf (rows) and rho (columns).", ""]
    for name in dict.fromkeys(r[0] for r in rows):
        md += [
            f"**{name}**",
            "",
            "| leaf \\ rho | " + " | ".join(f"{r * 1e3:g} mm" for r in RADII) + " |",
            "|---|" + "---|" * len(RADII),
        ]
        for leaf in LEAVES:
            vals = {r[2]: r[5] for r in rows if r[0] == name and r[1] == leaf}
            md.append(
                f"| {leaf * 1e3:g} mm | "
                + " | ".join(f"{vals[r]:.2f}" if r in vals else "" for r in RADII)
                + " |"
            )
        md.append("")
    (RESULTS / "analytic_bias.md").write_text("\n".join(md))
    print("\n".join(md))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(15, 3.6), sharey=True)
    for ax, name in zip(axes, dict.fromkeys(r[0] for r in rows)):
        for leaf in LEAVES:
            pts = [(r[2] / leaf, r[5]) for r in rows if r[0] == name and r[1] == leaf]
            if pts:
                ax.semilogx(*zip(*pts), "o-", label=f"leaf {leaf * 1e3:g} mm")
        ax.axhline(1, color="k", lw=0.8)
        ax.set_title(name)
        ax.set_xlabel("rho / leaf")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("median |n_rho| / analytic")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(RESULTS / "analytic_bias.png", dpi=110)


if __name__ == "__main__":
    main()
