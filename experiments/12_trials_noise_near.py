"""Grasp success under D435 depth noise and the thesis's 0.5 m near cut-off (issue 16, 7c).

Each scene is scanned four ways (noise-free or D435-like stereo noise of 0.08 px, near cut-off
0.2 m (D435) or 0.5 m (the thesis's Gazebo plugin)), ranked by LoCoMo on that cloud, and its
top-k grasps are executed in physics on the true object (C MuJoCo rollout, default protocol).
The 0.5 m cut-off loses the near views' returns and the noise roughens the surfaces LoCoMo
compares with the flat pads: this says what either costs in grasps that hold.

Usage:
  python experiments/12_trials_noise_near.py [--scenes soda_can cube mug] [--top-k 5] [--trials 4]
Writes experiments/results/trials_noise_near.md.
"""

import argparse
import dataclasses
import itertools

from _common import save_results  # noqa: E402

from jaxzms import Intrinsics  # noqa: E402
from jaxzms import grasping as grasp
from jaxzms.cloud import pipeline
from jaxzms.sim import execution as tr  # noqa: E402
from jaxzms.sim import scan, scene_registry  # noqa: E402
from jaxzms.tasks import trials


def cloud_of(name: str, near: float, noise_px: float, seed: int = 0):
    """The scan's cloud (1 mm leaf) of a named scene at a near cut-off and noise level."""
    cfg = pipeline.CloudConfig(intrinsics=Intrinsics.d435(640, 480), depth_min=near, noise_px=noise_px,
                                 fusion="none")  # as published (experiment 18 adds the fusion)
    views = scan.render_views([scene_registry.named_scene(name, layout="grid")], cfg)
    out, _ = pipeline.run_scan_clouds(views.depth, views.poses, 0.001, 0.002, cfg, seed=seed)
    return out.points[0][: int(out.count[0])]


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", nargs="+", default=["soda_can", "cube", "mug"])
    ap.add_argument("--top-k", type=int, default=5)
    ap.add_argument("--trials", type=int, default=4)
    args = ap.parse_args()
    cfg = tr.TrialConfig()
    lines = [f"LoCoMo top-{args.top_k} grasps x {args.trials} trials (trial 0 nominal, then +-"
             f"{cfg.position_noise * 1e3:g} mm / {cfg.rotation_noise_deg:g} deg noise), {cfg.gripper.name}, "
             f"grip {cfg.physics.grip_force:g} N, pad friction {cfg.physics.pad_friction:g}; clouds at 1 mm, "
             "640 x 480, thesis poses; C MuJoCo rollout.", "",
             "| scene | near (m) | noise (px) | cloud points | success@1 | success@k | failures "
             "(collision / empty / slip / drop) | mean LoCoMo R |", "|---|---|---|---|---|---|---|---|"]
    for name in args.scenes:
        sc = scene_registry.named_scene(name)
        tm = tr.build(sc, cfg)
        for near, noise in itertools.product((0.2, 0.5), (0.0, 0.08)):
            cloud = cloud_of(name, near, noise)
            gcfg = dataclasses.replace(grasp.GraspConfig(), top_k=args.top_k)
            gs = grasp.rank_grasps(cloud, gcfg)
            if not len(gs.score):
                lines.append(f"| {name} | {near:g} | {noise:g} | {len(cloud):,} | no feasible grasp | - | - "
                             "| - |")
                continue
            r = tr.run_trials(sc, gs.position, gs.rotation, gs.width, cfg, model=tm,
                              trials_per_grasp=args.trials)
            s = trials.summarize_trials(r)
            f = s["failures"]
            lines.append(f"| {name} | {near:g} | {noise:g} | {len(cloud):,} | {s['success_at_1']:.2f} | "
                         f"{s['success_at_k']:.2f} ({int(r.success.sum())}/{len(r.success)}) | "
                         f"{f['collision']} / {f['empty']} / {f['slip']} / {f['drop']} | "
                         f"{gs.score.mean():.3f} |")
            print(lines[-1], flush=True)
    save_results("trials_noise_near", lines)
