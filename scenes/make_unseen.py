"""A seeded set of objects nobody modelled: unions of boxes, bars and cylinders, 3-15 cm, like
machined parts, for developing and judging grasps on unseen objects (issue 24).

Each object is 2-5 primitives, each new one attached at a random point of one placed before
(boxes and bars axis-aligned in the part's frame or turned about one axis, cylinders upright or
lying), the whole scaled so its largest extent is 3-15 cm, then boolean-unioned (manifold3d)
into one closed mesh: what a user's CAD export looks like. The meshes are written in their own
frame, in an arbitrary orientation (a random rotation), as a user's file would be; jaxzms drops
and settles them before scanning.

Two splits, fixed by the object's index: `tune/` (objects 0..TUNE-1: parameters may be chosen
on these) and `test/` (the rest: only reported, never tuned on). `index.json` lists every object
with its seed, primitives, extent and whether a 2F-85 can span it (its smallest bounding-box
extent below 75 mm).

Usage:
  pip install -e ".[scenes]" && python scenes/make_unseen.py   # 200 objects, scenes/unseen/{tune,test}/
  python scenes/make_unseen.py --count 20 --out /tmp/unseen
  python scenes/make_unseen.py --first 1000 --count 400 --split tune --out /tmp/unseen_more
      # more parts to tune on (seeds 1000.., written to tune/ whatever their index)
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

TUNE = 60
"""Objects 0..TUNE-1 form the tuning split; the rest the test split."""

SPAN_2F85 = 0.075
"""A 2F-85 (85 mm stroke) can span an object whose smallest bounding-box extent is below this, m."""


def primitive(rng: np.random.Generator):
    """One primitive as (kind, dims, trimesh.Trimesh) in its own frame, centred at the origin."""
    import trimesh

    kind = rng.choice(["box", "bar", "cylinder"], p=[0.4, 0.35, 0.25])
    if kind == "box":
        dims = rng.uniform(0.015, 0.06, 3)
        mesh = trimesh.creation.box(dims)
    elif kind == "bar":
        dims = np.array([rng.uniform(0.06, 0.14), *rng.uniform(0.01, 0.03, 2)])
        mesh = trimesh.creation.box(dims)
    else:
        r, h = rng.uniform(0.008, 0.035), rng.uniform(0.01, 0.09)
        dims = np.array([r, h])
        mesh = trimesh.creation.cylinder(radius=r, height=h, sections=32)
    return str(kind), dims, mesh


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def axis_turn(rng: np.random.Generator) -> np.ndarray:
    """A turn about x, y or z: by a multiple of 90 degrees mostly, any angle sometimes."""
    angle = rng.choice([0.0, np.pi / 2]) if rng.random() < 0.7 else rng.uniform(0, np.pi)
    axis = np.eye(3)[rng.integers(3)]
    c, s = np.cos(angle), np.sin(angle)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + s * k + (1 - c) * k @ k


def make_object(seed: int):
    """(trimesh.Trimesh in an arbitrary orientation, description dict) of object `seed`."""
    import trimesh

    rng = np.random.default_rng([24, seed])
    parts, kinds = [], []
    for _ in range(int(rng.integers(2, 6))):
        kind, dims, mesh = primitive(rng)
        t = np.eye(4)
        t[:3, :3] = axis_turn(rng)
        if parts:
            anchor = parts[rng.integers(len(parts))]
            p, _ = trimesh.sample.sample_surface(anchor, 1, seed=int(rng.integers(2**31)))
            t[:3, 3] = p[0]
        mesh.apply_transform(t)
        parts.append(mesh)
        kinds.append({"kind": kind, "dims_m": [round(float(d), 4) for d in dims]})
    union = trimesh.boolean.union(parts, engine="manifold")
    extent = float(np.ptp(union.vertices, axis=0).max())
    target = rng.uniform(0.03, 0.15)
    union.apply_scale(target / extent)
    union.apply_translation(-union.bounds.mean(axis=0))
    bbox = np.sort(union.extents)
    rot = np.eye(4)
    rot[:3, :3] = random_rotation(rng)
    union.apply_transform(rot)
    info = {"seed": seed, "primitives": kinds, "extent_m": round(float(bbox[-1]), 4),
            "bbox_sorted_m": [round(float(b), 4) for b in bbox], "watertight": bool(union.is_watertight),
            "spannable_2f85": bool(bbox[0] < SPAN_2F85)}
    return union, info


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--count", type=int, default=200)
    ap.add_argument("--first", type=int, default=0, help="the first object's seed")
    ap.add_argument("--split", choices=["tune", "test"], help="put every object in this split "
                    "(default: seeds below TUNE tune, the rest test)")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "unseen")
    args = ap.parse_args(argv)
    index = []
    for seed in range(args.first, args.first + args.count):
        mesh, info = make_object(seed)
        split = args.split or ("tune" if seed < TUNE else "test")
        path = args.out / split / f"part_{seed:03d}.obj"
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.obj")
        mesh.export(tmp)
        tmp.replace(path)
        index.append({**info, "split": split, "file": str(path.relative_to(args.out))})
    (args.out / "index.json").write_text(json.dumps(index, indent=1) + "\n")
    n_span = sum(o["spannable_2f85"] for o in index)
    print(f"wrote {len(index)} objects to {args.out} ({n_span} spannable by a 2F-85)")


if __name__ == "__main__":
    main()
