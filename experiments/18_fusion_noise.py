"""Grasps under depth noise, without and with TSDF fusion (issue 33): rank-1 success and parts
with no feasible grasp on the generated unseen parts.

Each part is dropped from a seeded orientation and settled (`--pose drop`, as `jaxzms trial
--object PART`), its six thesis views rendered once, then for every condition seen through a
sensor, built into a cloud (fusion "none": each view deprojected; "tsdf": the views fused,
`kernels.tsdf`), planned on by the trial command's default planner (`PlannerConfig.for_command
("trial")`: antipodal, its fine retry, pinch; occlusion from the views as the sensor reported
them; verified rerank) and its top-k executed on the true mesh in C MuJoCo (one nominal trial
each). Conditions: ideal, noise_px = 0.08 (the old Gaussian disparity noise) and d435
(`SensorConfig.d435()`), each with fusion none, tsdf under the reported poses (+tsdf:
`TsdfConfig.bench_align` off) and tsdf with each view registered to the bench first
(+tsdf+bench, `kernels.bench`), then to each other in x, y and yaw (+tsdf+bench+align,
`kernels.view_align`).

Per part results go to OUT/NAME.json (rerunning skips them); the table to
experiments/results/fusion_noise.md (--table). Tune on `scenes/unseen/tune`, report on `test`.

Usage:
  python experiments/18_fusion_noise.py --split tune --count 8 --out /tmp/fusion_tune
  python experiments/18_fusion_noise.py --split test --count 13 --table
  python experiments/18_fusion_noise.py --split tune --count 2 --conditions d435+tsdf \\
      --tsdf trunc=0.008 voxel=0.002 --out /tmp/f   # try TSDF settings
  python experiments/18_fusion_noise.py --split test --first 43 --count 10 --conditions \
      d435noise+tsdf+bench d435quant+tsdf+bench d435shadow+tsdf+bench d435+tsdf+bench \
      --out experiments/results/fusion_ablation   # what each D435 effect costs (ABLATION)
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
from jaxzms.cloud import pipeline  # noqa: E402
from jaxzms.grasping.planner import PlanContext, PlannerConfig, plan  # noqa: E402
from jaxzms.io.atomic import atomic_open  # noqa: E402
from jaxzms.sim import (
    execution,  # noqa: E402
    scene_registry,  # noqa: E402
)
from jaxzms.sim import scan as sim_scan  # noqa: E402
from jaxzms.sim.sensor import SensorConfig  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONDITIONS = tuple(f"{sensor}{fusion}" for sensor in ("ideal", "noise0.08", "d435")
                   for fusion in ("", "+tsdf", "+tsdf+bench", "+tsdf+bench+align"))
ABLATION = {  # the D435 model's effects added one at a time (`SensorConfig` fields)
    "d435noise": dict(disparity_noise_px=0.08),
    "d435quant": dict(disparity_noise_px=0.08, depth_unit=0.001),
    "d435shadow": dict(disparity_noise_px=0.08, depth_unit=0.001, stereo_shadow=True, invalid_band=True,
                       flying_prob=0.5, dropout=0.01),
}
"""Sensors of the ablation (issue 33): noise only, + 1 mm depth quantisation, + stereo shadows, the
left invalid band, flying pixels and dropout; `d435` adds the pose error. Use them as the sensor
of a condition: `--conditions d435noise+tsdf+bench d435quant+tsdf+bench ...`."""
TOP_K = 5


def condition(label: str, tsdf: pipeline.TsdfConfig) -> tuple[SensorConfig, pipeline.CloudConfig]:
    """(sensor, cloud config) of a condition label: SENSOR, SENSOR+tsdf (the views' reported
    poses as they are: `bench_align` off, the first run's fusion), SENSOR+tsdf+bench (each
    view registered to the bench first) or SENSOR+tsdf+bench+align (then to each other in x, y
    and yaw, `TsdfConfig.align_rounds`, 2 rounds unless --tsdf align_rounds=N)."""
    sensor_name, _, fusion = label.partition("+")
    steps = set(fusion.split("+"))
    tsdf = dataclasses.replace(tsdf, bench_align="bench" in steps,
                               align_rounds=(tsdf.align_rounds or 2) if "align" in steps else 0)
    config = pipeline.CloudConfig(fusion="none" if not fusion else "tsdf", tsdf=tsdf)
    if sensor_name == "noise0.08":
        return SensorConfig.ideal(), dataclasses.replace(config, noise_px=0.08)
    if sensor_name in ABLATION:
        return SensorConfig(**ABLATION[sensor_name]), config
    return (SensorConfig.d435() if sensor_name == "d435" else SensorConfig.ideal()), config


def one_part(name: str, mesh: Path, labels, tsdf: pipeline.TsdfConfig, seed: int,
             planner: PlannerConfig | None = None) -> dict:
    """Every condition's plan and trial outcomes on one part (`planner`: the trial command's
    unless given)."""
    planner = planner or PlannerConfig.for_command("trial")
    t0 = time.perf_counter()
    sc = scene_registry.resting_scene(name, mesh_file=mesh, pose="drop", seed=seed)
    rendered = sim_scan.render_views([sc], pipeline.CloudConfig())
    tc = execution.TrialConfig()
    model = execution.build(sc, tc)
    cfg = dataclasses.replace(gr.GraspConfig(), top_k=TOP_K)
    row = {"object": name, "seed": seed, "render_s": time.perf_counter() - t0, "conditions": {}}
    for label in labels:
        t1 = time.perf_counter()
        sensor, config = condition(label, tsdf)
        views = sim_scan.sense_views(rendered, config, sensor, seed=seed)
        res, info = pipeline.run_scan_clouds(views.depth, views.poses, 0.001, 0.008, config, seed=seed)
        cloud = res.points[0][: int(res.count[0])]
        t2 = time.perf_counter()
        grasps, pinfo = plan(cloud, cfg, planner, views=views, cloud_config=config,
                             context=PlanContext(trial=tc, seed=seed))
        out = {"points": int(len(cloud)), "above_5mm": int((cloud[:, 2] > 0.005).sum()),
               "cloud_s": t2 - t1, "compile_s": info.compile_s, "plan_s": time.perf_counter() - t2,
               "feasible": int(len(grasps.score)), "stage": pinfo["stage"], "rejected": grasps.rejected,
               "unknown_voxels": pinfo["unknown_voxels"]}
        if len(grasps.score):
            r = execution.run_trials(sc, grasps.position, grasps.rotation, grasps.width, tc, model=model)
            out.update(success=r.success.astype(int).tolist(), failure=r.failure.tolist())
        out["seconds"] = time.perf_counter() - t1
        row["conditions"][label] = out
        print(f"  {name} {label}: {out['points']:,} points, feasible {out['feasible']}, "
              f"stage {out['stage']}, "
              f"success {out.get('success', '-')}, {out['seconds']:.1f} s", flush=True)
    return row


def table(rows: list[dict], labels, title: str) -> str:
    lines = [f"### {title}", "",
             "| condition | parts | rank-1 success | success@5 | no feasible grasp | pinch fallback "
             "| median cloud points | mean plan s |", "|---|---|---|---|---|---|---|---|"]
    for label in labels:
        rs = [r["conditions"][label] for r in rows if label in r.get("conditions", {})]
        if not rs:
            continue
        top1 = np.mean([bool(r.get("success", [0])[0]) for r in rs])
        any5 = np.mean([any(r.get("success", [])) for r in rs])
        none = sum(r["feasible"] == 0 for r in rs)
        pinch = sum(r["stage"].endswith("pinch") for r in rs)
        points = int(np.median([r["points"] for r in rs]))
        lines.append(f"| {label} | {len(rs)} | {top1:.2f} | {any5:.2f} | {none} ({none / len(rs):.0%}) "
                     f"| {pinch} | {points:,} | {np.mean([r['plan_s'] for r in rs]):.1f} |")
    return "\n".join(lines) + "\n"


def parse_tsdf(items) -> pipeline.TsdfConfig:
    kw = {}
    for item in items or ():
        key, _, value = item.partition("=")
        kw[key] = (value if key == "weighting" else int(value) if key in ("max_points", "align_rounds")
                   else float(value))
    return pipeline.TsdfConfig(**kw)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--split", choices=["tune", "test"], default="test")
    ap.add_argument("--count", type=int, default=13)
    ap.add_argument("--first", type=int, default=0, help="skip this many parts of the split")
    ap.add_argument("--parts", nargs="+", help="these parts of the split (names), not --first/--count")
    ap.add_argument("--conditions", nargs="+", default=list(CONDITIONS))
    ap.add_argument("--tsdf", nargs="*", help="TsdfConfig fields as key=value")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--pool", type=int, help="the planner's pool (default: the trial command's)")
    ap.add_argument("--out", type=Path, default=ROOT / "experiments" / "results" / "fusion_noise")
    ap.add_argument("--table", action="store_true", help="write experiments/results/fusion_noise.md")
    args = ap.parse_args(argv)
    tsdf = parse_tsdf(args.tsdf)
    files = sorted((ROOT / "scenes" / "unseen" / args.split).glob("*.obj"))
    files = ([f for f in files if f.stem in set(args.parts)] if args.parts
             else files[args.first: args.first + args.count])
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for k, mesh in enumerate(files):
        path = args.out / f"{mesh.stem}.json"
        row = json.loads(path.read_text()) if path.is_file() else {"object": mesh.stem, "conditions": {}}
        todo = [c for c in args.conditions if c not in row.get("conditions", {})]
        if todo:
            try:
                planner = PlannerConfig.for_command("trial")
                if args.pool is not None:
                    planner = dataclasses.replace(planner, pool=args.pool)
                new = one_part(mesh.stem, mesh, todo, tsdf, args.seed, planner)
                row["conditions"].update(new["conditions"])
                row.update({k2: v for k2, v in new.items() if k2 != "conditions"})
            except ValueError as err:  # no rest pose, etc.: recorded, not hidden
                row["error"] = str(err)
            row["tsdf"] = tsdf.to_json()
            with atomic_open(path, "w") as f:
                json.dump(row, f, indent=1)
        rows.append(row)
        print(f"[{k + 1}/{len(files)}] {mesh.stem}", flush=True)
        if todo:  # one process compiling for many parts ran out of mapped memory for executables
            # ("LLVM ERROR: Unable to allocate section memory", as experiment 14 saw): release them
            import jax

            jax.clear_caches()
    title = (f"{args.split}: {len(rows)} parts ({files[0].stem}..{files[-1].stem}), drop seed {args.seed}, "
             f"tsdf {tsdf.to_json()}")
    text = table(rows, args.conditions, title)
    print(text)
    if args.table:
        with atomic_open(ROOT / "experiments" / "results" / "fusion_noise.md", "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
