"""The clutter-clearing benchmark of VGN (CoRL 2020) and GIGA (RSS 2021) on jaxzms: R rounds of
pile and packed scenes of 5 objects, grasped until the bench is empty or 2 attempts in a row
fail; success rate (held / grasps attempted) and percent cleared, per layout.

Objects are drawn per round (seeded) from a named set: `unseen-test` / `unseen-tune`
(scenes/unseen's splits), `organic-test` / `organic-tune` (scenes/organic's), `library` (jaxzms's
objects but two_cubes), or a folder of meshes.
Each round is one `jaxzms clear --objects ... --layout L --max-failures 2 --seed S [--sensor d435]`
run, kept in OUT/SET[_d435]/L_seedS/ (rerunning skips finished rounds); the table, with its seeds,
goes to OUT/clutter_benchmark_SET[_d435].md. `--sensor d435` scans every attempt through the D435
model (`jaxzms.sim.sensor`), its views fused over the clutter workspace's TSDF.

Published (simulated, single view unless said): GIGA packed 87.9 % success / 86.0 % cleared,
pile 69.8 / 51.1; VGN 74.5 / 79.2 and 60.7 / 44.0; multi-view GIGA 88.8 / 69.6 success.

Usage:
  python experiments/15_clutter_benchmark.py --set unseen-test --rounds 40
  python experiments/15_clutter_benchmark.py --set unseen-test --rounds 40 --sensor d435
  for k in 0 1 2 3; do python experiments/15_clutter_benchmark.py --shard $k/4 & done; wait   # 4 processes
  python experiments/15_clutter_benchmark.py --report      # then the table of every round on disk
  python experiments/15_clutter_benchmark.py --set library --rounds 2 --out /tmp/bench   # smoke
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
from jaxzms import cli  # noqa: E402
from jaxzms.io.atomic import atomic_open  # noqa: E402
from jaxzms.io.folders import check_complete  # noqa: E402
from jaxzms.sim import meshes  # noqa: E402
from jaxzms.sim import scene as scn  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OBJECTS_PER_SCENE = 5
PUBLISHED = {"pile": "GIGA 69.8 / 51.1, VGN 60.7 / 44.0", "packed": "GIGA 87.9 / 86.0, VGN 74.5 / 79.2"}


def object_set(name: str) -> list[Path]:
    family, _, split = name.partition("-")
    if family in ("unseen", "organic") and split in ("tune", "test"):
        return sorted((ROOT / "scenes" / family / split).glob("*.obj"))
    if name == "library":
        return [scn.object_dir() / f"{k}.obj" for k in sorted(meshes.OBJECTS) if k != "two_cubes"]
    folder = Path(name)
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in (".obj", ".stl", ".ply"))
    if not files:
        raise SystemExit(f"{folder}: no .obj / .stl / .ply meshes")
    return files


def one_round(files: list[Path], layout: str, seed: int, out: Path, sensor: str = "ideal",
              extra: tuple[str, ...] = ()) -> dict:
    folder = out / f"{layout}_seed{seed}"
    try:
        check_complete(folder)
    except (FileNotFoundError, ValueError):
        rng = np.random.default_rng([15, seed])
        pick = [str(files[i]) for i in rng.choice(len(files), OBJECTS_PER_SCENE, replace=False)]
        try:
            cli.main(["clear", "--objects", *pick, "--layout", layout, "--max-failures", "2",
                      "--seed", str(seed), "--sensor", sensor, *extra, "--out", str(folder)])
        except SystemExit as err:  # a layout that does not settle: recorded, not hidden
            row = {"layout": layout, "seed": seed, "error": str(err)}
            with atomic_open(out / f"{layout}_seed{seed}.error.json", "w") as f:
                json.dump(row, f)
            return row
    return json.loads((folder / "summary.json").read_text())


def table(rows: list[dict], set_name: str, sensor: str = "ideal") -> str:
    lines = [f"### Clutter benchmark on `{set_name}` ({OBJECTS_PER_SCENE} objects, --max-failures 2, "
             f"sensor {sensor})", "",
             "| layout | rounds | success rate | percent cleared | attempts | pushes | "
             "attempts per cleared | lost | failed rounds | published |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    missed: dict = {}
    for layout in ("pile", "packed"):
        rs = [r for r in rows if r.get("layout", r.get("scene", "")).startswith(layout) and "objects" in r]
        errs = sum(1 for r in rows if r.get("layout") == layout and "error" in r)
        if not rs:
            continue
        grasped = sum(r["grasp_attempts"] for r in rs)
        held = sum(round((r["success_rate"] or 0) * r["grasp_attempts"]) for r in rs)
        cleared = sum(r["cleared"] for r in rs) / sum(r["objects"] for r in rs)
        n_cleared = sum(r["cleared"] for r in rs)
        lines.append(f"| {layout} | {len(rs)} | {held / max(grasped, 1):.3f} | {100 * cleared:.1f} | "
                     f"{sum(r['attempts'] for r in rs)} | {sum(r.get('pushes', 0) for r in rs)} | "
                     f"{sum(r['attempts'] for r in rs) / max(n_cleared, 1):.2f} | "
                     f"{sum(r['lost'] for r in rs)} | {errs} | {PUBLISHED[layout]} |")
        for r in rs:  # per object: why it was not cleared (the round's stop, or lost off the bench)
            for name in r.get("lost_names", []):
                missed.setdefault(name, []).append(f"{layout} {r['seed']}: lost")
            for o in r.get("remaining_objects", []):
                missed.setdefault(o["name"] if isinstance(o, dict) else str(o), []).append(
                    f"{layout} {r['seed']}: {r['stop_reason']}")
    by_type: dict = {}  # objects held, per layout and grasp type
    for r in rows:
        for a in r.get("attempt_rows", []):
            if a.get("success"):
                key = (r.get("layout", ""), a.get("type") or "antipodal")
                by_type[key] = by_type.get(key, 0) + 1
    held_by = ", ".join(f"{lay} {t} {n}" for (lay, t), n in sorted(by_type.items())) or "none"
    seeds = sorted({r.get("seed", -1) for r in rows})
    errors = [f"- {r['layout']} seed {r['seed']}: {r['error']}" for r in rows if "error" in r]
    per_object = [f"- {name}: {', '.join(why)}" for name, why in sorted(missed.items())]
    return ("\n".join(lines) + f"\n\nHeld, by grasp type: {held_by}\n\nseeds {seeds}\n\n"
            "Not cleared, per object (layout seed: why):\n"
            + "\n".join(per_object or ["- none"]) + "\n\nRounds not run:\n"
            + "\n".join(errors or ["- none"]) + "\n")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", default="unseen-test")
    ap.add_argument("--rounds", type=int, default=40)
    ap.add_argument("--layouts", nargs="+", default=["pile", "packed"])
    ap.add_argument("--report", action="store_true", help="only tabulate the rounds already done")
    ap.add_argument("--first-seed", type=int, default=0, help="run seeds from this one (the table reads all)")
    ap.add_argument("--shard", default="0/1", help="K/N: run only the rounds whose index %% N == K "
                    "(N processes side by side, one folder)")
    ap.add_argument("--sensor", choices=["ideal", "d435"], default="ideal",
                    help="the depth camera of every scan (d435: the sensor model, fused views)")
    ap.add_argument("--clear-args", default="", help="more `jaxzms clear` options for every round, one "
                    "string (e.g. \"--rerank verified --pool 5\"); name the variant with --tag")
    ap.add_argument("--tag", default="", help="suffix of the variant's folder and table name")
    ap.add_argument("--out", type=Path, default=ROOT / "experiments" / "results" / "clutter_benchmark")
    args = ap.parse_args(argv)
    files = object_set(args.set)
    name = args.set if args.sensor == "ideal" else f"{args.set}_{args.sensor}"
    name += f"_{args.tag}" if args.tag else ""
    extra = tuple(shlex.split(args.clear_args))
    rows, fresh = [], 0  # fresh: rounds run by this process
    try:
        shard, shards = (int(v) for v in args.shard.split("/"))
        assert 0 <= shard < shards
    except (ValueError, AssertionError):
        raise SystemExit(f"--shard must be K/N with 0 <= K < N, got {args.shard!r}") from None
    todo = [(s, lay) for s in range(args.rounds) for lay in args.layouts]
    for i, (seed, layout) in enumerate(todo):
        done = (args.out / name / f"{layout}_seed{seed}" / "summary.json").is_file()
        refused = args.out / name / f"{layout}_seed{seed}.error.json"
        if (args.report or seed < args.first_seed or i % shards != shard) and not done:
            if refused.is_file():  # a round the layout refused: counted, not run again here
                rows.append(json.loads(refused.read_text()))
            continue
        row = one_round(files, layout, seed, args.out / name, args.sensor, extra)
        row.setdefault("layout", layout)
        row.setdefault("seed", seed)
        rows.append(row)
        said = row.get("error") or (f"{row['cleared']}/{row['objects']} cleared, "
                                    f"success {row['success_rate']}")
        print(f"{layout} seed {seed}: {said}", flush=True)
        fresh += not done
        if not done and fresh % 3 == 0:  # compiled programs pile up until LLVM runs out of room
            jax.clear_caches()
    text = table(rows, args.set, args.sensor)
    with atomic_open(args.out / f"clutter_benchmark_{name}.md", "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    main()
