"""A second seeded family of objects nobody modelled (issue 37): smooth, organic shapes, unlike
the machined unions of `make_unseen.py`: lumpy blobs, superquadrics, thin sticks and flat stones.

Each shape is star-shaped about its centre, so it is made by moving the vertices of an icosphere
(subdivided 3 times, 642 vertices) along their directions to the radius r(d) of the shape and
stays closed and manifold (sticks: a capsule, bent a little). Kinds (drawn in turn, so every
split holds each kind):

  blob         an ellipsoid (axes 2-6 cm) with 2-4 smooth lumps (Gaussian bumps of r over the
               sphere of directions, +-35 % of the radius, 25-50 degrees wide);
  superquadric a superellipsoid, axes 1.5-5 cm, exponents e1, e2 in [0.35, 1.6] (from box-like
               through round to pinched);
  stick        a capsule 5-10 mm thick and 6-15 cm long, bent by up to 8 mm at its middle;
  stone        a flattened ellipsoid, 3-8 cm across and 1-2.5 cm thick, with gentle noise.

Meshes are written in their own frame in a random orientation, as a user's file would be; jaxzms
drops and settles them before scanning. Two splits by index: `tune/` (objects 0..TUNE-1:
parameters may be chosen on these) and `test/` (the rest: only reported). `index.json` lists each
object's seed, kind, parameters, bounding box and whether a 2F-85 can span it.

Usage:
  python scenes/make_organic.py                       # 100 objects, scenes/organic/{tune,test}/
  python scenes/make_organic.py --count 8 --out /tmp/organic
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

TUNE = 30
"""Objects 0..TUNE-1 form the tuning split; the rest the test split."""

SPAN_2F85 = 0.075
"""A 2F-85 (85 mm stroke) can span an object whose smallest bounding-box extent is below this, m."""

KINDS = ("blob", "superquadric", "stick", "stone")


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def ellipsoid_radius(d: np.ndarray, axes) -> np.ndarray:
    """(N,) radius of the ellipsoid with semi-axes `axes` along unit directions d (N, 3)."""
    return 1.0 / np.sqrt(((d / np.asarray(axes)) ** 2).sum(1))


def superquadric_radius(d: np.ndarray, axes, e1: float, e2: float) -> np.ndarray:
    """(N,) radius of the superellipsoid ((|x/a|^(2/e2) + |y/b|^(2/e2))^(e2/e1) + |z/c|^(2/e1) = 1)
    along unit directions d (N, 3): F is homogeneous of degree 2/e1, so r = F(d)^(-e1/2)."""
    a, b, c = axes
    x, y, z = np.abs(d[:, 0]) / a, np.abs(d[:, 1]) / b, np.abs(d[:, 2]) / c
    f = (x ** (2 / e2) + y ** (2 / e2)) ** (e2 / e1) + z ** (2 / e1)
    return f ** (-e1 / 2)


def lumps(d: np.ndarray, rng: np.random.Generator, count: int, amplitude: float, width_deg) -> np.ndarray:
    """(N,) 1 + a sum of Gaussian bumps over the sphere of directions (random centres, signs)."""
    out = np.ones(len(d))
    for _ in range(count):
        c = rng.normal(size=3)
        c /= np.linalg.norm(c)
        w = np.radians(rng.uniform(*width_deg))
        angle = np.arccos(np.clip(d @ c, -1, 1))
        out += rng.uniform(-1, 1) * amplitude * np.exp(-0.5 * (angle / w) ** 2)
    return out


def make_object(seed: int):
    """(trimesh.Trimesh in an arbitrary orientation, description dict) of object `seed`."""
    import trimesh

    rng = np.random.default_rng([37, seed])
    kind = KINDS[seed % len(KINDS)]
    if kind == "stick":
        radius, length = rng.uniform(0.0025, 0.005), rng.uniform(0.06, 0.15)
        mesh = trimesh.creation.capsule(height=length - 2 * radius, radius=radius, count=[16, 16])
        mesh = mesh.subdivide_to_size(0.012)  # rings along the shaft, so the bend shows
        bend = rng.uniform(0, 0.008)
        v = mesh.vertices.copy()
        v[:, 0] += bend * (1 - (2 * v[:, 2] / length) ** 2)
        mesh = trimesh.Trimesh(v, mesh.faces)
        params = {"diameter_m": round(2 * radius, 4), "length_m": round(length, 4), "bend_m": round(bend, 4)}
    else:
        sphere = trimesh.creation.icosphere(subdivisions=3)
        d = sphere.vertices / np.linalg.norm(sphere.vertices, axis=1, keepdims=True)
        if kind == "blob":
            axes = rng.uniform(0.01, 0.03, 3)
            n = int(rng.integers(2, 5))
            r = ellipsoid_radius(d, axes) * lumps(d, rng, n, 0.35, (25, 50))
            params = {"axes_m": np.round(axes, 4).tolist(), "lumps": n}
        elif kind == "superquadric":
            axes = rng.uniform(0.0075, 0.025, 3)
            e1, e2 = rng.uniform(0.35, 1.6, 2)
            r = superquadric_radius(d, axes, e1, e2)
            params = {"axes_m": np.round(axes, 4).tolist(), "e1": round(e1, 3), "e2": round(e2, 3)}
        else:  # stone
            axes = np.array([*rng.uniform(0.015, 0.04, 2), rng.uniform(0.005, 0.0125)])
            r = ellipsoid_radius(d, axes) * lumps(d, rng, 3, 0.12, (30, 60))
            params = {"axes_m": np.round(axes, 4).tolist()}
        mesh = trimesh.Trimesh(d * r[:, None], sphere.faces)
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    bbox = np.sort(mesh.extents)
    rot = np.eye(4)
    rot[:3, :3] = random_rotation(rng)
    mesh.apply_transform(rot)
    info = {"seed": seed, "kind": kind, "params": params, "extent_m": round(float(bbox[-1]), 4),
            "bbox_sorted_m": [round(float(b), 4) for b in bbox], "watertight": bool(mesh.is_watertight),
            "spannable_2f85": bool(bbox[0] < SPAN_2F85)}
    return mesh, info


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "organic")
    args = ap.parse_args(argv)
    index = []
    for seed in range(args.count):
        mesh, info = make_object(seed)
        if not info["watertight"]:
            raise RuntimeError(f"organic object {seed} ({info['kind']}) is not watertight")
        split = "tune" if seed < TUNE else "test"
        path = args.out / split / f"org_{seed:03d}.obj"
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.obj")
        mesh.export(tmp, digits=6, include_normals=False)
        tmp.replace(path)
        index.append({**info, "split": split, "file": str(path.relative_to(args.out))})
    tmp = args.out / "index.json.tmp"
    tmp.write_text(json.dumps(index, indent=1) + "\n")
    tmp.replace(args.out / "index.json")
    kinds = {k: sum(o["kind"] == k for o in index) for k in KINDS}
    print(f"wrote {len(index)} objects to {args.out}: {kinds}")


if __name__ == "__main__":
    main()
