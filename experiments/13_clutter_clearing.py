"""Clutter clearing: settled piles scanned, grasped and emptied one grasp at a time (issue 16.6).

Each world is a settled drop of --objects library objects (`scene_registry.clutter`, seed s). An
attempt scans it (thesis poses, 640 x 480), ranks LoCoMo grasps on the assembled cloud and
executes the best one in C MuJoCo with every object free (`jaxzms.tasks.clearing`); what was lifted
is taken away, the rest settle again, and the bench is scanned anew, until it is empty or three
attempts in a row fail. Goal (issue 16): >= 90 % of objects cleared at <= 1.2 attempts each.

Every world's run is written to results/clearing/<set>_seed_<s>/ (attempts.csv, clearing.png,
summary.json) as it ends; a rerun skips the worlds already there (resumable).

Usage:
  python experiments/13_clutter_clearing.py [--objects 8] [--seeds 0 1 2 3 4] [--set fits-2f85|library]
      [--gripper 2f85|2f140]
Writes experiments/results/clutter_clearing_<set>.md.
"""

import argparse
import json
import time

from _common import RESULTS, save_results

from jaxzms.sim import scene_registry
from jaxzms.sim.gripper_specs import PRESETS
from jaxzms.tasks import clearing

SETS = {"fits-2f85": ["soda_can", "cube", "mug", "drill", "door_handle"], "library": None}
"""Object sets: what a 2F-85 can hold in any resting pose (no flat gear or disk, which lie wider
than its 85 mm stroke and thinner than a side grasp clears the bench; no 16 cm bowl), and the
whole library (all but two_cubes)."""


def run_world(n: int, seed: int, config: clearing.ClearingConfig, names, label: str) -> dict:
    folder = RESULTS / "clearing" / f"{label}_seed_{seed}"
    marker = folder / "summary.json"
    if marker.is_file():
        done = json.loads(marker.read_text())
        if done.get("objects") == n:
            return done
    t0 = time.perf_counter()
    scene = scene_registry.clutter(n, [seed], names=names)[0]
    run = clearing.clear_bench(scene, config, progress=True)
    clearing.write_clearing(folder, run, scene, {"seed": seed, "wall_s": time.perf_counter() - t0})
    return json.loads(marker.read_text())


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--objects", type=int, default=8)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--set", choices=sorted(SETS), default="fits-2f85")
    ap.add_argument("--gripper", choices=sorted(PRESETS), default="2f85")
    args = ap.parse_args()
    cfg = clearing.ClearingConfig().with_gripper(PRESETS[args.gripper])
    label = args.set if args.gripper == "2f85" else f"{args.set}_{args.gripper}"
    rows = [run_world(args.objects, s, cfg, SETS[args.set], label) for s in args.seeds]
    n = sum(r["objects"] for r in rows)
    cleared = sum(r["cleared"] for r in rows)
    attempts = sum(r["attempts"] for r in rows)
    fails: dict[str, int] = {}
    judged: dict[str, int] = {}
    for r in rows:
        for k, v in r["failures"].items():
            fails[k] = fails.get(k, 0) + v
        for k, v in r.get("trial_failures", r["failures"]).items():
            judged[k] = judged.get(k, 0) + v
    lines = [f"Clutter clearing: {len(rows)} settled worlds of {args.objects} objects (seeds {args.seeds}, "
             f"set {args.set}: {SETS[args.set] or 'the library'}); "
             f"LoCoMo's best grasp per attempt, {cfg.trial.gripper.name}, "
             f"grip {cfg.trial.physics.grip_force:g} N, "
             f"stop after {cfg.max_failures} failures in a row.", "",
             "| seed | objects | attempts | cleared | lost | left | cleared share | attempts per cleared | failed attempts | trials judged failed | wall (s) |",  # noqa: E501 (a table row)
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    def modes(counts):
        return ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) or "-"

    for r in rows:
        f = f"{modes(r['failures'])} | {modes(r.get('trial_failures', r['failures']))}"
        lines.append(f"| {r['seed']} | {r['objects']} | {r['attempts']} | {r['cleared']} | {r['lost']} | "
                     f"{r['remaining']} | {r['cleared_fraction']:.2f} | "
                     f"{r['attempts_per_cleared'] or float('nan'):.2f} | {f} | "
                     f"{r.get('wall_s', float('nan')):.0f} |")
    per = attempts / cleared if cleared else float("nan")
    lines.append(f"| all | {n} | {attempts} | {cleared} | {sum(r['lost'] for r in rows)} | "
                 f"{sum(r['remaining'] for r in rows)} | {cleared / n:.2f} | {per:.2f} | "
                 f"{modes(fails)} | {modes(judged)} | |")
    save_results(f"clutter_clearing_{label}", lines)
