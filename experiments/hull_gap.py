"""How far each object's true surface lies outside the shape the grasp trials collide with.

MuJoCo collides each convex part (`sim.physics_objects.convex_parts`) as the convex hull of at
most `ObjectPhysics.max_hull_vertices` of its vertices (MuJoCo's `maxhullvert`, 32 by default
here, chosen for MJX's collision cost). The cameras render the full mesh, so the planner sees a
surface the physics does not have. This measures the gap: the true surface sampled by area, each
sample's signed distance past the nearest collision hull's facet planes (> 0: outside every
hull, i.e. the sensed surface stands at least that far off the physics shape: past a hull's
edges and corners the largest facet-plane distance is a lower bound), per object and set, for
several vertex limits, read from the compiled model's own hull graphs. The gap includes the
convex decomposition's own error (the library's CoACD parts: 2.5 mm at any limit), not only
the vertex limit's.

    python experiments/hull_gap.py [--sets library organic-tune unseen-tune] [--limits 32 64 128 256]

Writes experiments/results/hull_gap.md.
"""

from __future__ import annotations

import argparse
import importlib

import mujoco
import numpy as np
from _common import save_results
from scipy.spatial import ConvexHull

from jaxzms.sim import meshes
from jaxzms.sim import physics_objects as po


def outside(path, limit: int, samples: int = 20_000) -> np.ndarray:
    """(samples,) each true-surface sample's distance outside the collision shape, m (< 0 inside)."""
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="o")
    for k, part in enumerate(po.convex_parts(path)):
        mesh = spec.add_mesh(name=f"p{k}")
        mesh.uservert = np.asarray(part, float).ravel().tolist()
        mesh.maxhullvert = limit
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"p{k}")
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    pts = meshes.sample_surface(meshes.load_mesh(path), samples)
    best = np.full(len(pts), np.inf)
    for g in range(model.ngeom):
        m = model.geom_dataid[g]
        if model.mesh_graphadr[m] < 0:
            raise ValueError(f"{path}: part {g} has no convex hull graph")
        adr, nv = model.mesh_graphadr[m], model.mesh_graph[model.mesh_graphadr[m]]
        ids = model.mesh_graph[adr + 2 + nv: adr + 2 + 2 * nv]  # the hull's vertex ids
        first = model.mesh_vertadr[m]
        v = model.mesh_vert[first: first + model.mesh_vertnum[m]].astype(float)
        v = v @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
        eq = ConvexHull(v[ids]).equations
        best = np.minimum(best, np.max(pts @ eq[:, :3].T + eq[:, 3], axis=1))
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sets", nargs="+", default=["library", "organic-tune", "unseen-tune"])
    ap.add_argument("--limits", nargs="+", type=int, default=[32, 64, 128, 256])
    a = ap.parse_args()
    object_set = importlib.import_module("15_clutter_benchmark").object_set
    lines = ["Each object's true surface outside its collision shape (mm): per object the 95th percentile "
             "and the largest of 20,000 area samples, then the median and the worst over the set.", "",
             "| set | objects | maxhullvert | median p95 | median max | worst max |",
             "|---|---|---|---|---|---|"]
    worst = {}
    for name in a.sets:
        files = object_set(name)
        for limit in a.limits:
            d = np.array([[np.percentile(x, 95), x.max()] for x in (outside(f, limit) for f in files)]) * 1e3
            lines.append(f"| {name} | {len(files)} | {limit} | {np.median(d[:, 0]):.2f} "
                         f"| {np.median(d[:, 1]):.2f} | {d[:, 1].max():.2f} |")
            if limit == a.limits[0]:
                k = int(np.argmax(d[:, 1]))
                worst[name] = (files[k].name, d[k, 1])
            print(lines[-1], flush=True)
    lines += ["", f"Worst object at maxhullvert {a.limits[0]}: " + ", ".join(
        f"{s}: {n} {mm:.1f} mm" for s, (n, mm) in worst.items()) + "."]
    save_results("hull_gap", lines)


if __name__ == "__main__":
    main()
