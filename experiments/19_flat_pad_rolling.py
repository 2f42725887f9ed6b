"""Why top-down grasps drop flat, smooth parts (issue 37's organic family): the 2F-85's flat pads
closed across a flattened round part at its centre of mass, in 12 directions, held or not.

Each part is dropped and settled as `jaxzms trial --object` does (seed 0), then grasped in
physics (the trial protocol, C MuJoCo) with the grasp centre over its centre of mass (MuJoCo's
body CoM), the finger tips 3.5 mm above the bench (the pinches' and the fingertip grasps' height)
and the closing axis at 0, 15, ..., 165 deg about z, nominal pose. Parts: an analytic oblate
ellipsoid 64 x 68 x 20 mm and the organic tune split's flat stones. For each direction the width
between the support points and how far apart in height those two points lie on the true mesh.

What it shows (CPU, 2026-12-24; results/flat_pad_rolling.md): 48 of 96 centred grasps held. The
parts narrower than ~50 mm across (org_011, org_019: height / width >= 0.45) held in all 12
directions; those 60-77 mm across (height / width <= 0.32: the ellipsoid, org_003, org_007,
org_023, org_027) in 2-5 of 12; org_015 (41 x 62 mm) held across its narrow side and slipped
across its wide one. The support points' height offset tells nothing. Two flat pads squeezing a
smooth body across its long axis meet it at two points, and the grasp is second-order unstable
to rolling about the pads' y axis when the contact curvature radii sum to less than the width
(Howard and Kumar, "On the stability of grasped objects", IEEE T-RA 1996): ~3-6 mm against
~64 mm here. The pads' torsional friction resists turning about the closing axis, not this
rolling, so whether such a trial survives rests on the settle's last tilt and the patch's few
contacts: a coin toss, which the verified reranker's model (k-means convex hulls: flat facets,
area contacts) does not see. Not tuned away: the gripper's physics (rolling friction 1e-4,
MuJoCo's default) is left as it is; a grasp chooser could prefer the narrow side (tall for its
width) of a flat, smooth part.

Usage:
  python experiments/19_flat_pad_rolling.py [--parts org_003 org_007 ...]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import mujoco
import numpy as np
import trimesh
from _common import save_results

from jaxzms.sim import execution as tr
from jaxzms.sim import scene as scn
from jaxzms.sim.scene_registry import SceneChoice
from jaxzms.sim.trial_world import TrialConfig

ROOT = Path(__file__).resolve().parents[1]
STONES = ("org_003", "org_007", "org_011", "org_015", "org_019", "org_023", "org_027")
TIPS = 0.0035
ANGLES = np.arange(12) * np.pi / 12


def ellipsoid(folder: Path) -> Path:
    m = trimesh.creation.icosphere(subdivisions=4)
    m.vertices *= [0.032, 0.034, 0.010]
    path = folder / "ellipsoid_64x68x20.obj"
    m.export(path)
    return path


def frames() -> np.ndarray:
    z = np.array([0.0, 0.0, -1.0])
    out = []
    for a in ANGLES:
        x = np.array([np.cos(a), np.sin(a), 0.0])
        out.append(np.stack([x, np.cross(z, x), z], 1))
    return np.array(out)


def one_part(path: Path, cfg: TrialConfig) -> dict:
    sc = SceneChoice(object=path).scenes(1, 0)[0]
    tm = tr.build(sc, cfg)
    d = mujoco.MjData(tm.model)
    mujoco.mj_forward(tm.model, d)
    body = next(i for i in range(tm.model.nbody) if tm.model.body(i).name.startswith("object_0"))
    com = d.xipos[body] - scn.BASE_IN_WORLD
    rot = frames()
    pos = np.tile([com[0], com[1], TIPS + cfg.gripper.pad_height / 2], (len(rot), 1))
    res = tr.run_trials(sc, pos, rot, np.full(len(rot), 0.06), cfg, model=tm)
    obj = sc.objects[0]
    mesh = trimesh.load(obj.mesh_file, force="mesh")
    mesh.vertices = obj.world_vertices(np.asarray(mesh.vertices)) - scn.BASE_IN_WORLD
    pts = np.asarray(trimesh.sample.sample_surface(mesh, 40000, seed=0)[0])
    rows = []
    for k, r in enumerate(rot):
        rel = pts - [com[0], com[1], 0.0]
        x, y, z = rel @ r[:, 0], rel @ r[:, 1], pts[:, 2]
        win = (np.abs(y) <= cfg.gripper.pad_width / 2) & (z >= TIPS) & (z <= TIPS + cfg.gripper.pad_height)
        lo, hi = x[win].min(), x[win].max()
        z_lo = z[win & (x <= lo + 0.001)].mean()
        z_hi = z[win & (x >= hi - 0.001)].mean()
        rows.append((float(np.degrees(ANGLES[k])), str(res.failure[k]), float(hi - lo),
                     float(abs(z_hi - z_lo))))
    return {"part": path.stem, "height": float(pts[:, 2].max()), "mass": float(tm.model.body_mass[body]),
            "rows": rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--parts", nargs="*", default=list(STONES), help="organic tune parts (org_NNN)")
    args = ap.parse_args()
    cfg = TrialConfig()
    with tempfile.TemporaryDirectory() as tmp:
        tune = ROOT / "scenes" / "organic" / "tune"
        paths = [ellipsoid(Path(tmp))] + [tune / f"{p}.obj" for p in args.parts]
        parts = [one_part(p, cfg) for p in paths]
    lines = ["### Flat pads across flat smooth parts, centred on the CoM, 12 directions (nominal trials)", "",
             "| part | height mm | mass g | held | "
             + " | ".join(f"{a:.0f} deg" for a in np.degrees(ANGLES)) + " |",
             "|---|---|---|---|" + "---|" * len(ANGLES)]
    for p in parts:
        held = sum(f == "none" for _, f, _, _ in p["rows"])
        cells = [f"{'held' if f == 'none' else f} (w {w * 1000:.0f}, dz {dz * 1000:.1f})"
                 for _, f, w, dz in p["rows"]]
        lines.append(f"| {p['part']} | {p['height'] * 1000:.1f} | {p['mass'] * 1000:.0f} | {held}/12 | "
                     + " | ".join(cells) + " |")
    total = sum(sum(f == "none" for _, f, _, _ in p["rows"]) for p in parts)
    lines += ["", f"Held {total} of {12 * len(parts)}. Cells: outcome (w: width between the support points, "
              "dz: their height offset on the true mesh, mm)."]
    save_results("flat_pad_rolling", lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
