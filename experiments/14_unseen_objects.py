"""Grasps on objects nobody modelled (issue 24): top-1 success, success@5, clean success and
"no feasible grasp" on the generated unseen parts and on the library, per ranker.

Each object is dropped from a seeded orientation and settled (`--pose drop`), scanned with the
thesis's six views, and ranked four ways on the sensed cloud only:
  locomo          LoCoMo's R, collisions against the visible cloud (the earlier behaviour);
  locomo+occl     the same, also rejecting candidates that sweep unknown space;
  verified        locomo+occl's best 10 re-ranked by simulated trials on the sensed model;
  random          a seeded random order of locomo+occl's feasible candidates;
  trial           the `jaxzms trial` command's own planner (`PlannerConfig.for_command("trial")`:
                  verified, its pool of 5 across the chain's entries);
  trial+rolling   the same with the `rolling` reranker before verified (narrow side first).
The top 5 of each are executed on the true mesh (C MuJoCo, the `jaxzms trial` protocol, one
nominal trial each): success = held after the lift and the shake. Verified ranking's precision:
of its candidates predicted to hold (simulated success >= 0.5), the fraction that held on the
true object.

Per object results are kept in OUT/objects/NAME.json (rerunning skips them); the table goes to
OUT/unseen_objects.md and .csv. Tune on `scenes/unseen/tune`, report on `scenes/unseen/test`.

Usage:
  python experiments/14_unseen_objects.py --split test --count 100
  python experiments/14_unseen_objects.py --library
  python experiments/14_unseen_objects.py --split tune --count 5 --out /tmp/u   # smoke run
  python experiments/14_unseen_objects.py --split test --sensor d435 --rankers trial verified

`--sensor d435` scans through `SensorConfig.d435()` (fused, as `jaxzms scan --sensor d435`);
its objects and table get the sensor's name (objects_test_d435/, unseen_objects_test_d435.md).
`--rankers` runs only those labels; an object's JSON missing a label is rerun for it.
`--family organic` takes the second generated family (`scenes/make_organic.py`: blobs,
superquadrics, sticks, stones) instead of `scenes/unseen` (objects_organic_test/, ...).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
from jaxzms import grasping as gr  # noqa: E402
from jaxzms.cloud.pipeline import CloudConfig  # noqa: E402
from jaxzms.grasping.planner import PlanContext, PlannerConfig, plan  # noqa: E402
from jaxzms.io.atomic import atomic_open  # noqa: E402
from jaxzms.sim import (  # noqa: E402
    execution,  # noqa: E402
    meshes,
    scene_registry,
)
from jaxzms.sim import scan as sim_scan  # noqa: E402
from jaxzms.sim.sensor import SensorConfig  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RANKERS = {"locomo": PlannerConfig(occlusion=False), "locomo+occl": PlannerConfig(),
           "verified": PlannerConfig(rerank=("verified",)), "random": PlannerConfig(ranker="random"),
           "trial": PlannerConfig.for_command("trial"),
           "trial+rolling": dataclasses.replace(PlannerConfig.for_command("trial"),
                                                rerank=("rolling", "verified"))}
"""Each label's planner (the planner's own chain: antipodal, its finer retry, then pinch)."""
TOP_K = 5
CLEAR_EVERY = 20
"""Objects between releases of JAX's compiled programs (see main)."""


def one_object(name: str, mesh: Path | None, seed: int, labels=tuple(RANKERS), sensor: str = "ideal") -> dict:
    """The outcomes of the rankers `labels` on one object (dropped with `seed`, scanned through
    the named sensor)."""
    t0 = time.perf_counter()
    pose = "drop"
    sc = scene_registry.resting_scene(name, mesh_file=mesh, pose=pose, seed=seed)
    sens = SensorConfig.d435() if sensor == "d435" else SensorConfig.ideal()
    cloud_config = sim_scan.fusion_for([sc], CloudConfig(), sens)
    views, cloud = sim_scan.scan_cloud(sc, cloud_config, sensor=sens, seed=seed)
    tc = execution.TrialConfig()
    cfg = dataclasses.replace(gr.GraspConfig(), top_k=TOP_K)
    model = execution.build(sc, tc)
    row = {"object": name, "seed": seed, "points": int(len(cloud)), "scan_s": time.perf_counter() - t0,
           "resting_quat_wxyz": sc.objects[0].orientation.tolist(), "sensor": sensor, "rankers": {}}
    for label in labels:
        planner = RANKERS[label]
        t1 = time.perf_counter()
        grasps, info = plan(cloud, cfg, planner, views=views, cloud_config=cloud_config,
                            context=PlanContext(trial=tc, seed=seed))
        plan_s = time.perf_counter() - t1
        out = {"feasible": int(len(grasps.score)), "plan_s": plan_s,
               "unknown_voxels": info["unknown_voxels"], "rejected": grasps.rejected,
               "stage": info["stage"],
               "fallback": "pinch" if "pinch" in info["stage"] else (
                   "" if info["stage"] in ("antipodal", "") else info["stage"].split(":")[-1]),
               "types": sorted(set(map(str, grasps.type)))}
        if len(grasps.score):
            res = execution.run_trials(sc, grasps.position, grasps.rotation, grasps.width, tc, model=model)
            out.update(success=res.success.astype(int).tolist(), failure=res.failure.tolist(),
                       clean=res.clean.astype(int).tolist(), position=grasps.position.round(4).tolist())
            if "verified" in planner.rerank:
                out["predicted"] = info["predicted_success"][: len(grasps.score)]
        row["rankers"][label] = out
    row["seconds"] = time.perf_counter() - t0
    return row


def spannable() -> set:
    """Names of the generated parts a 2F-85 can span (scenes/unseen/ and scenes/organic/
    index.json); library objects count as spannable unless wider than the stroke every way
    (gear, disk, bowl)."""
    names = set()
    for family in ("unseen", "organic"):
        index = ROOT / "scenes" / family / "index.json"
        if index.is_file():
            names |= {Path(o["file"]).stem for o in json.loads(index.read_text()) if o["spannable_2f85"]}
    return names | {"soda_can", "cube", "mug", "door_handle", "drill"}


def summarize(rows: list[dict], labels=tuple(RANKERS)) -> list[dict]:
    table = []
    span = spannable()
    for label in labels:
        rs = [r["rankers"][label] for r in rows if label in r["rankers"]]
        if not rs:
            continue
        n = len(rs)
        top1 = [bool(r.get("success", [0])[0]) for r in rs]
        any5 = [any(r.get("success", [])) for r in rs]
        clean1 = [bool(r.get("clean", [0])[0]) for r in rs]
        none = [r["feasible"] == 0 for r in rs]
        none_span = [r["rankers"][label]["feasible"] == 0 for r in rows
                     if r["object"] in span and label in r["rankers"]]
        entry = {"ranker": label, "objects": n, "top1": np.mean(top1), "success@5": np.mean(any5),
                 "clean_top1": np.mean(clean1), "no_feasible": np.mean(none),
                 "no_feasible_spannable": np.mean(none_span) if none_span else float("nan"),
                 "plan_s": np.mean([r["plan_s"] for r in rs]),
                 "pinch": int(sum(r.get("fallback") == "pinch" for r in rs))}
        if "verified" in RANKERS[label].rerank:
            pred = [(p >= 0.5, s) for r in rs for p, s in zip(r.get("predicted", []), r.get("success", []))]
            held = [s for p, s in pred if p]
            entry["precision"] = float(np.mean(held)) if held else float("nan")
        table.append(entry)
    return table


def markdown(table: list[dict], title: str) -> str:
    lines = [f"### {title}", "", "| ranker | objects | top-1 | success@5 | clean top-1 | no feasible "
             "| no feasible, 2F-85 spannable | pinch fallback | plan s/object | verified precision |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for e in table:
        prec = f"{e['precision']:.2f}" if "precision" in e else "-"
        lines.append(f"| {e['ranker']} | {e['objects']} | {e['top1']:.2f} | {e['success@5']:.2f} | "
                     f"{e['clean_top1']:.2f} | {e['no_feasible']:.2f} | {e['no_feasible_spannable']:.2f} | "
                     f"{e['pinch']} | {e['plan_s']:.1f} | {prec} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--split", choices=["tune", "test"], default="test")
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--library", action="store_true", help="the library objects instead of the unseen set")
    ap.add_argument("--family", choices=["unseen", "organic"], default="unseen",
                    help="the generated family (scenes/unseen or scenes/organic)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--report", action="store_true", help="only tabulate the objects already done")
    ap.add_argument("--out", type=Path, default=ROOT / "experiments" / "results" / "unseen")
    ap.add_argument("--sensor", choices=["ideal", "d435"], default="ideal")
    ap.add_argument("--rankers", nargs="+", choices=list(RANKERS),
                    default=["locomo", "locomo+occl", "verified", "random"])
    args = ap.parse_args(argv)
    if args.library:
        items = [(k, None) for k in sorted(meshes.OBJECTS) if k != "two_cubes"]
        tag = "library"
    else:
        files = sorted((ROOT / "scenes" / args.family / args.split).glob("*.obj"))[: args.count]
        items = [(f.stem, f) for f in files]
        tag = args.split if args.family == "unseen" else f"{args.family}_{args.split}"
    if args.sensor != "ideal":
        tag = f"{tag}_{args.sensor}"
    folder = args.out / f"objects_{tag}"
    folder.mkdir(parents=True, exist_ok=True)
    rows = []
    for k, (name, mesh) in enumerate(items):
        path = folder / f"{name}.json"
        row = json.loads(path.read_text()) if path.is_file() else None
        todo = [lab for lab in args.rankers if row is None or lab not in row.get("rankers", {})]
        if row is not None and (not todo or "error" in row or args.report):
            rows.append(row)
            continue
        if args.report:
            continue
        try:
            new = one_object(name, mesh, args.seed, todo, args.sensor)
            if row is not None:
                new["rankers"] = {**row["rankers"], **new["rankers"]}
            row = new
        except ValueError as err:  # no rest pose, etc.: recorded, not hidden
            row = {"object": name, "error": str(err)}
        with atomic_open(path, "w") as f:
            json.dump(row, f, indent=1)
        rows.append(row)
        if (k + 1) % CLEAR_EVERY == 0:
            # One process compiling for ~45 objects ran out of mapped memory for the executables
            # ("LLVM ERROR: Unable to allocate section memory"); releasing them keeps it going.
            import jax

            jax.clear_caches()
        done = [r for r in rows if "rankers" in r]
        print(f"[{k + 1}/{len(items)}] {name}: " + ", ".join(
            f"{lab} {r.get('success', ['-'])[:1]}" for lab, r in row.get("rankers", {}).items()), flush=True)
    done = [r for r in rows if "rankers" in r]
    table = summarize(done, [lab for lab in RANKERS if any(lab in r["rankers"] for r in done)])
    title = f"{tag}: {len(done)} objects (errors: {len(rows) - len(done)}), drop seed {args.seed}"
    text = markdown(table, title)
    with atomic_open(args.out / f"unseen_objects_{tag}.md", "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    main()
