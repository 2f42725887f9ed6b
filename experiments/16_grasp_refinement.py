"""Do grasps refined by gradient hold more often? (issue 28): LoCoMo's top grasps on unseen parts,
before and after `grasping.rerankers.refine.refine_grasps` (gradient ascent of the soft-window LoCoMo
score on the sensed cloud), each executed in C MuJoCo on the true mesh.

Each part is dropped from a seeded orientation and settled, scanned with the thesis's six views
and ranked by LoCoMo with the unknown space (`planner.plan`, ranker locomo). Its top 5 antipodal
grasps are refined (parts whose plan fell back to the FINE leaf or to pinches are skipped: the
refinement moves pad contacts at the ranking's own leaf). Every grasp, original and refined, is
tried `--trials` times: trial 0 at the nominal pose, the rest with pose noise (`--noise-mm`,
`--noise-deg`: 5 mm and 5 degrees, wider than the trial protocol's 2 mm / 2 degrees, under which
LoCoMo's top grasps on the tune parts all held), so "held under noise" measures how robust a
pose is, not only whether it holds once. Per part results go to OUT/objects_SPLIT/NAME.json
(rerunning skips them); the table to OUT/grasp_refinement_SPLIT.md.

Usage:
  python experiments/16_grasp_refinement.py --split test --count 30
  python experiments/16_grasp_refinement.py --split tune --count 3 --out /tmp/r   # smoke run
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
from jaxzms.grasping.rerankers.refine import RefineConfig, refine_grasps  # noqa: E402
from jaxzms.io.atomic import atomic_open  # noqa: E402
from jaxzms.sim import (
    execution,  # noqa: E402
    scene_registry,  # noqa: E402
)
from jaxzms.sim import scan as sim_scan  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TOP_K = 5
CLEAR_EVERY = 10


def one_object(name: str, mesh: Path, seed: int, trials: int, noise_mm: float, noise_deg: float) -> dict:
    t0 = time.perf_counter()
    sc = scene_registry.resting_scene(name, mesh_file=mesh, pose="drop", seed=seed)
    views, cloud = sim_scan.scan_cloud(sc)
    tc = execution.TrialConfig()
    cfg = dataclasses.replace(gr.GraspConfig(), top_k=TOP_K)
    noisy = dataclasses.replace(tc, position_noise=noise_mm / 1e3, rotation_noise_deg=noise_deg)
    grasps, info = plan(cloud, cfg, PlannerConfig(), views=views, cloud_config=CloudConfig(),
                        context=PlanContext(trial=tc, seed=seed))
    row = {"object": name, "seed": seed, "feasible": int(len(grasps.score))}
    if info["stage"] != "antipodal":  # no grasp, or the finer retry, or pinches
        row["skipped"] = {"pinch": "pinch", "antipodal:fine": "fine"}.get(info["stage"], "no grasp")
        return row
    t1 = time.perf_counter()
    refined, how = refine_grasps(grasps, cfg, RefineConfig(), obstacles=info.get("unknown_points"))
    row["refine_s"] = time.perf_counter() - t1
    model = execution.build(sc, tc)
    for label, g in (("original", grasps), ("refined", refined)):
        res = execution.run_trials(sc, g.position, g.rotation, g.width, noisy, model=model,
                                    trials_per_grasp=trials, seed=seed)
        held = np.asarray(res.success, bool).reshape(len(g.score), trials)
        row[label] = {"nominal": held[:, 0].astype(int).tolist(), "noisy": held[:, 1:].mean(1).tolist(),
                      "failure": np.asarray(res.failure).reshape(len(g.score), trials)[:, 0].tolist()}
    row.update(score_before=how.score_before.tolist(), score_after=how.score_after.tolist(),
               moved_mm=(1e3 * how.moved_m).tolist(), turned_deg=np.degrees(how.turned_rad).tolist(),
               changed=how.refined.astype(int).tolist(), seconds=time.perf_counter() - t0)
    return row


def paired_interval(diff: np.ndarray, seed: int = 0, draws: int = 4000) -> tuple[float, float]:
    """95 % bootstrap interval of the mean of paired differences (resampling parts)."""
    if not len(diff):
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    means = rng.choice(diff, (draws, len(diff))).mean(1)
    return float(np.quantile(means, 0.025)), float(np.quantile(means, 0.975))


def table(rows: list[dict], title: str) -> str:
    done = [r for r in rows if "original" in r]
    skipped = [r for r in rows if "skipped" in r]
    lines = [f"### {title}", "", f"{len(done)} parts refined ({TOP_K} grasps each); skipped {len(skipped)} "
             f"({', '.join(sorted({r['skipped'] for r in skipped})) or '-'}).", ""]
    if not done:
        return "\n".join(lines) + "\n"
    sel = [(r, np.asarray(r["changed"], bool)) for r in done]
    lines += ["| measure | original | refined | refined - original (95 % interval over parts) |",
              "|---|---|---|---|"]
    for key, label in (("nominal", "held, nominal pose (all grasps)"),
                       ("noisy", "held under pose noise (all grasps)")):
        per_part = np.array([[np.mean(r["original"][key]), np.mean(r["refined"][key])] for r in done])
        lo, hi = paired_interval(per_part[:, 1] - per_part[:, 0])
        lines.append(f"| {label} | {per_part[:, 0].mean():.3f} | {per_part[:, 1].mean():.3f} | "
                     f"{per_part[:, 1].mean() - per_part[:, 0].mean():+.3f} ({lo:+.3f}, {hi:+.3f}) |")
    moved = [(np.asarray(r["original"]["noisy"])[m], np.asarray(r["refined"]["noisy"])[m])
             for r, m in sel if m.any()]
    o = np.concatenate([a for a, _ in moved]) if moved else np.zeros(0)
    f = np.concatenate([b for _, b in moved]) if moved else np.zeros(0)
    lines.append(f"| held under pose noise (the {len(o)} grasps refinement moved) | "
                 f"{o.mean() if len(o) else float('nan'):.3f} | "
                 f"{f.mean() if len(f) else float('nan'):.3f} | - |")
    top1 = np.array([[r["original"]["nominal"][0], r["refined"]["nominal"][0]] for r in done])
    lines.append(f"| rank 1 held, nominal | {top1[:, 0].mean():.3f} | {top1[:, 1].mean():.3f} | - |")
    before = np.concatenate([r["score_before"] for r in done])
    after = np.concatenate([r["score_after"] for r in done])
    refined = np.concatenate([r["changed"] for r in done]).astype(bool)
    moved_mm = np.concatenate([r["moved_mm"] for r in done])[refined]
    turned = np.concatenate([r["turned_deg"] for r in done])[refined]
    lines += ["", f"LoCoMo R: mean {before.mean():.3f} -> {after.mean():.3f}; "
              f"{refined.mean():.0%} of grasps moved "
              f"(median {np.median(moved_mm) if len(moved_mm) else 0:.1f} mm, "
              f"{np.median(turned) if len(turned) else 0:.1f} deg); refinement "
              f"{np.mean([r['refine_s'] for r in done]):.1f} s per part (5 grasps, compile included)."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--split", choices=["tune", "test"], default="test")
    ap.add_argument("--count", type=int, default=30)
    ap.add_argument("--trials", type=int, default=8, help="trials per grasp (trial 0 nominal)")
    ap.add_argument("--noise-mm", type=float, default=5.0, help="pose noise of trials 1.., +- mm per axis")
    ap.add_argument("--noise-deg", type=float, default=5.0, help="largest rotation of trials 1.., degrees")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=ROOT / "experiments" / "results" / "refinement")
    args = ap.parse_args(argv)
    if args.trials < 2:
        raise SystemExit("--trials must be >= 2 (trial 0 is the nominal pose, the rest are noisy)")
    files = sorted((ROOT / "scenes" / "unseen" / args.split).glob("*.obj"))[: args.count]
    folder = args.out / f"objects_{args.split}"
    folder.mkdir(parents=True, exist_ok=True)
    rows = []
    for k, f in enumerate(files):
        path = folder / f"{f.stem}.json"
        if path.is_file():
            rows.append(json.loads(path.read_text()))
            continue
        try:
            row = one_object(f.stem, f, args.seed, args.trials, args.noise_mm, args.noise_deg)
        except ValueError as err:  # no rest pose, etc.: recorded, not hidden
            row = {"object": f.stem, "skipped": f"error: {err}"}
        with atomic_open(path, "w") as fh:
            json.dump(row, fh, indent=1)
        rows.append(row)
        if (k + 1) % CLEAR_EVERY == 0:
            import jax

            jax.clear_caches()
        print(f"[{k + 1}/{len(files)}] {f.stem}: " + (row.get("skipped") or
              f"R {np.mean(row['score_before']):.3f} -> {np.mean(row['score_after']):.3f}, noisy held "
              f"{np.mean(row['original']['noisy']):.2f} -> {np.mean(row['refined']['noisy']):.2f}"),
              flush=True)
    text = table(rows, f"Gradient refinement on `{args.split}` parts ({len(rows)}), drop seed {args.seed}, "
                       f"{args.trials} trials per grasp, noise {args.noise_mm:g} mm / {args.noise_deg:g} deg")
    with atomic_open(args.out / f"grasp_refinement_{args.split}.md", "w") as fh:
        fh.write(text)
    print(text)


if __name__ == "__main__":
    main()
