"""Grasp baselines (issue 16, experiment 7a): LoCoMo against simple choosers on the same candidates.

Each object is scanned (thesis poses, 640 x 480, 1 mm assembly voxel) and LoCoMo's candidates are
generated once (`rank_grasps(..., exhaustive=True)`, every candidate collision-tested, all the
feasible ones kept: antipodal within the friction cone, approach within 60 degrees of straight
down, clear of the bench, fingers and palm clear of the cloud, enough points under each pad).
Four choosers then order that one pool and take k grasps with the same 1 cm / 20 degree
separation rule as `rank_grasps`:

  locomo     LoCoMo's rank R (the default ranking; equal to `rank_grasps(top_k=k)`);
  random     a seeded uniform shuffle of the feasible pool (the score ignored);
  top-down   the feasible candidates by tilt(rad) + |centre - centroid| / CENTROID_SCALE, the most
             vertical grasp nearest the cloud's centroid first (a hand-written heuristic);
  centroid   LoCoMo with the thesis's centroid weight, `GraspConfig(centroid_sigma=SIGMA)`: R x
             exp(-d^2 / 2 sigma^2), ranked by the library (same seed, so the same candidates).

Every chosen grasp is executed in C MuJoCo (`run_trials`; default `TrialConfig`: 60 N, pad
friction 1, lift 20 cm, shake +-5 cm) `--trials` times with the same seeded noise for every
chooser (trial 0 nominal, the others +-2 mm / 2 degrees; rank r, trial t gets the same offset
whichever chooser picked the grasp). The centroid sigma, 30 mm, is about the radius of the
can and the cube's half-diagonal: a grasp one object radius off the centroid keeps ~60 % of
its score. A further `--pool` random feasible grasps, each at its
nominal pose and once with noise, estimate the base rate: how often a feasible candidate drawn
at random holds, and whether LoCoMo's score separates the ones that hold from the ones that fail.

Protocols: "default" (the `TrialConfig` defaults above) and "stress" (`STRESS`: 20 N, pad
friction 0.3, +-5 mm / 5 degrees), since the default protocol holds nearly every feasible grasp.

Objects: soda_can, cube, mug, bowl (the bowl with its rim settings: voxel 2 mm, rho 8 mm, 1024
anchors) and an L-shaped bracket the project never saw (an extruded L, 90 x 40 mm foot, 60 mm
upright, 10 mm thick; written to a temporary OBJ and scanned through `scene_registry.user_scene`).

Usage:
  python experiments/11_grasp_baselines.py [--objects soda_can cube mug bowl bracket] [--top-k 5]
      [--trials 10] [--pool 60] [--sigma 0.03] [--seed 0] [--no-stress]
Writes experiments/results/grasp_baselines.md (the table) and grasp_baselines.csv (one row per
trial).
"""

import argparse
import csv
import dataclasses
import math
import os
import tempfile
import time
from pathlib import Path

import jax
import mujoco  # noqa: E402
import numpy as np
from _common import RESULTS, save_results  # noqa: E402

from jaxzms import Intrinsics  # noqa: E402
from jaxzms import grasping as grasp
from jaxzms.cloud import pipeline
from jaxzms.io.atomic import atomic_open  # noqa: E402
from jaxzms.sim import execution as tr  # noqa: E402
from jaxzms.sim import scan as sim_scan  # noqa: E402
from jaxzms.sim import scene as scn  # noqa: E402
from jaxzms.sim import scene_registry  # noqa: E402

PER_OBJECT = {"bowl": dict(voxel_size=0.002, radius=0.008, num_anchors=1024)}
"""The big bowl fits no 85 mm stroke except at its 5 mm rim (as experiments/06 and 09)."""
CENTROID_SCALE = 0.05
"""Top-down heuristic: 5 cm from the centroid cost as much as 1 rad (57 degrees) of tilt."""
METHODS = ("locomo", "random", "top-down", "centroid")
STRESS = dict(grip_force=20.0, pad_friction=0.3, position_noise=0.005, rotation_noise_deg=5.0)
"""The stress protocol: the 2F-85's least force, pads as slippery as LoCoMo's friction cone
assumes (mu 0.3), and 2.5x the default pose noise."""


def bracket_mesh(folder: Path) -> Path:
    """An L bracket (an L profile in x-z extruded 40 mm along y), metres, as OBJ in `folder`."""
    import trimesh

    foot, rise, thick, depth = 0.09, 0.06, 0.01, 0.04
    prof = [(0, 0), (foot, 0), (foot, thick), (thick, thick), (thick, rise), (0, rise)]  # star from 0
    v = [(x, y, z) for y in (-depth / 2, depth / 2) for x, z in prof]
    n = len(prof)
    faces = [(0, i + 1, i) for i in range(1, n - 1)] + [(n, n + i, n + i + 1) for i in range(1, n - 1)]
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, n + j), (i, n + j, n + i)]
    mesh = trimesh.Trimesh(np.array(v), np.array(faces), process=True)
    trimesh.repair.fix_normals(mesh)
    assert mesh.is_watertight and mesh.volume > 0, "bracket mesh must be closed"
    path = folder / "l_bracket.obj"
    mesh.export(path)
    return path


def make_scene(name: str, tmp: Path) -> scn.Scene:
    if name == "bracket":
        return scene_registry.user_scene(bracket_mesh(tmp))
    return scene_registry.named_scene(name)


def scan_scene(sc: scn.Scene, voxel_size: float = 0.001) -> np.ndarray:
    """(N, 3) assembled cloud of a scene in base_link (`sim.scan.scan_cloud`, as `_common.named_cloud`)."""
    cfg = pipeline.CloudConfig(intrinsics=Intrinsics.d435(640, 480))
    return sim_scan.scan_cloud(sc, cfg, pipeline.ZmsConfig(voxel_size, 2 * voxel_size))[1]


def separated(order, position, rotation, k: int, min_sep: float) -> np.ndarray:
    """The first k of `order` that are not within min_sep (and SAME_ANGLE_DEG in closing axis
    and approach) of an earlier pick: `rank_grasps`'s separation rule, for any order."""
    cos_same = math.cos(math.radians(grasp.SAME_ANGLE_DEG))
    picked = []
    for i in order:
        if picked:
            p = np.asarray(picked)
            near = np.linalg.norm(position[p] - position[i], axis=1) < min_sep
            axis = np.abs(rotation[p][:, :, 0] @ rotation[i][:, 0]) > cos_same
            appr = rotation[p][:, :, 2] @ rotation[i][:, 2] > cos_same
            if np.any(near & axis & appr):
                continue
        picked.append(int(i))
        if len(picked) == k:
            break
    return np.asarray(picked, int)


def tilt(rotation) -> np.ndarray:
    """Angle of each approach (column 2) from straight down, radians."""
    return np.arccos(np.clip(-rotation[:, 2, 2], -1, 1))


def choose(pool: grasp.GraspSet, cloud, gcfg, args, rng) -> dict:
    """Per chooser: (position, rotation, width) of its k grasps, best first."""
    pos, rot, k, sep = pool.position, pool.rotation, args.top_k, gcfg.min_separation
    centroid = pool.cloud.mean(0)
    cost = tilt(rot) + np.linalg.norm(pos - centroid, axis=1) / CENTROID_SCALE
    idx = {"locomo": separated(np.arange(len(pos)), pos, rot, k, sep),  # pool is score-ordered
           "random": separated(rng.permutation(len(pos)), pos, rot, k, sep),
           "top-down": separated(np.argsort(cost, kind="stable"), pos, rot, k, sep)}
    out = {m: (pos[i], rot[i], pool.width[i]) for m, i in idx.items()}
    cw = grasp.rank_grasps(cloud, dataclasses.replace(gcfg, centroid_sigma=args.sigma), top_k=k)
    gap = np.min(np.linalg.norm(cw.position[:, None] - pos[None], axis=-1), axis=1)
    if gap.max() > 1e-6:
        print(f"  note: centroid-weighted grasps {gap.max() * 1e3:.3f} mm off the shared pool")
    out["centroid"] = (cw.position, cw.rotation, cw.width)
    return out


def describe(p, r, centroid) -> str:
    return (f"tilt {np.degrees(tilt(r)).mean():.0f} deg, "
            f"{np.linalg.norm(p - centroid, axis=1).mean() * 1e3:.0f} mm from centroid")


def rate(success) -> str:
    return f"{success.mean():.2f} ({int(success.sum())}/{len(success)})" if len(success) else "-"


def fails(res) -> str:
    return " / ".join(str(int(np.sum(res.failure == f))) for f in tr.FAILURES[1:])


def nearest(positions, pool) -> np.ndarray:
    """Index into the pool of the candidate at each centre."""
    return np.argmin(np.linalg.norm(positions[:, None] - pool.position[None], axis=-1), axis=1)


def finger_floor(gripper, position, rotation) -> float:
    """Height above the bench (base_link z = 0) of the lowest corner of the fingers and palm,
    open to the full stroke (as the trial gripper opens) at this grasp pose, m."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) / 2
    z = [((c + signs * size) @ rotation.T + position)[:, 2].min()
         for c, size in grasp.gripper_boxes(gripper, gripper.stroke)]
    return float(min(z))


def csv_rows(name, protocol, method, res, pool, centroid, gripper) -> list[dict]:
    nominal = res.grasp_position[res.trial == 0]  # grasp-major: one nominal trial per grasp
    j = nearest(nominal, pool)[res.grasp]
    rows = []
    for i in range(len(res.success)):
        pos, rot = res.grasp_position[i], res.grasp_rotation[i]
        rows.append({"object": name, "protocol": protocol, "method": method, "rank": int(res.grasp[i]) + 1,
                     "trial": int(res.trial[i]), "success": int(res.success[i]),
                     "failure": str(res.failure[i]), "locomo_score": f"{pool.score[j[i]]:.4f}",
                     "width_mm": f"{pool.width[j[i]] * 1e3:.1f}",
                     "tilt_deg": f"{np.degrees(tilt(rot[None]))[0]:.1f}",
                     "centroid_mm": f"{np.linalg.norm(pos - centroid) * 1e3:.1f}",
                     "centre_z_mm": f"{pos[2] * 1e3:.1f}",
                     "finger_floor_mm": f"{finger_floor(gripper, pos, rot) * 1e3:.1f}"})
    return rows


def pool_split(res, score) -> str:
    """Pool: success of the nominal trials and of the noisy ones, the noisy ones' failures, their
    success in the upper and the lower half of LoCoMo's score, and mean R held / failed."""
    nom, noisy = res.trial == 0, res.trial == 1
    r = score[res.grasp[noisy]]
    s = res.success[noisy]
    hi = r >= np.median(r)
    mean = lambda m: f"{r[m].mean():.3f}" if m.any() else "-"  # noqa: E731
    f = " / ".join(str(int(np.sum(res.failure[noisy] == k))) for k in tr.FAILURES[1:])
    return (f"{rate(res.success[nom])} | {rate(s)} | {f} | {rate(s[hi])} | {rate(s[~hi])} | "
            f"{mean(s)} / {mean(~s)}")


def protocols(args, cfg: tr.TrialConfig) -> dict:
    """name -> (TrialConfig, pad friction): the default protocol and the stress one."""
    out = {"default": (cfg, None)}
    if args.stress:
        phys = dataclasses.replace(cfg.physics, grip_force=STRESS["grip_force"])
        out["stress"] = (dataclasses.replace(cfg, physics=phys, position_noise=STRESS["position_noise"],
                                             rotation_noise_deg=STRESS["rotation_noise_deg"]),
                         STRESS["pad_friction"])
    return out


def run_object(name, tmp, args, cfg, tables, rows):
    t0 = time.perf_counter()
    sc = make_scene(name, Path(tmp))
    gcfg = dataclasses.replace(grasp.GraspConfig(), **PER_OBJECT.get(name, {}))
    cloud = scan_scene(sc)
    every = gcfg.num_anchors * gcfg.partners * gcfg.rotations
    pool = grasp.rank_grasps(cloud, gcfg, top_k=every, min_separation=0.0, exhaustive=True)
    t_rank = time.perf_counter() - t0
    if len(pool.score) == 0:
        tables["choosers"].append(f"| {name} | all | 0 | no feasible grasp | | | | | |")
        return
    centroid = pool.cloud.mean(0)
    rng = np.random.default_rng(args.seed)
    chosen = choose(pool, cloud, gcfg, args, rng)
    draw = rng.choice(len(pool.score), size=min(args.pool, len(pool.score)), replace=False)
    ref = chosen["locomo"][0]
    physics = 0.0
    for proto, (pcfg, mu) in protocols(args, cfg).items():
        tm = tr.build(sc, pcfg)
        for method in METHODS:
            p, r, w = chosen[method]
            res = tr.run_trials(sc, p, r, w, pcfg, trials_per_grasp=args.trials, seed=0, model=tm,
                                pad_friction=mu)
            physics += res.wall_s
            rows += csv_rows(name, proto, method, res, pool, centroid, pcfg.gripper)
            shared = int(np.sum(np.min(np.linalg.norm(p[:, None] - ref[None], axis=-1), axis=1) < 1e-6))
            tables["choosers"].append(
                f"| {name} | {proto} | {pool.feasible:,} | {method} | {rate(res.success[res.grasp == 0])} | "
                f"{rate(res.success)} | {fails(res)} | {shared} | {describe(p, r, centroid)} | "
                f"{pool.score[nearest(p, pool)].mean():.3f} |")
        if len(draw):  # each drawn grasp: its nominal trial and one noisy trial
            res = tr.run_trials(sc, pool.position[draw], pool.rotation[draw], pool.width[draw], pcfg,
                                trials_per_grasp=2, seed=1, model=tm, pad_friction=mu)
            physics += res.wall_s
            rows += csv_rows(name, proto, "pool", res, pool, centroid, pcfg.gripper)
            tables["pool"].append(f"| {name} | {proto} | {len(draw)} of {pool.feasible:,} | "
                                  f"{pool_split(res, pool.score[draw])} |")
    print("\n".join(tables["choosers"][-4 * len(protocols(args, cfg)):]), flush=True)
    print(f"  {name}: scan + pool {t_rank:.1f} s, physics {physics:.1f} s, total "
          f"{time.perf_counter() - t0:.1f} s, load {os.getloadavg()[0]:.1f}", flush=True)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--objects", nargs="+", default=["soda_can", "cube", "mug", "bowl", "bracket"])
    ap.add_argument("--top-k", type=int, default=5)
    ap.add_argument("--trials", type=int, default=10, help="trials per chosen grasp (trial 0 nominal)")
    ap.add_argument("--pool", type=int, default=60, help="random feasible grasps tried once each (0: none)")
    ap.add_argument("--sigma", type=float, default=0.03, help="centroid_sigma of the 'centroid' chooser, m")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random choosers")
    ap.add_argument("--no-stress", dest="stress", action="store_false", help="the default protocol only")
    args = ap.parse_args()
    cfg = tr.TrialConfig()
    t_start, load0 = time.perf_counter(), os.getloadavg()[0]
    tables: dict = {"choosers": [], "pool": []}
    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="jaxzms_baselines_") as tmp:
        for name in args.objects:
            run_object(name, tmp, args, cfg, tables, rows)
    total = time.perf_counter() - t_start
    pooled = []
    for proto in protocols(args, cfg):
        for method in METHODS:
            sel = [r for r in rows if r["protocol"] == proto and r["method"] == method]
            one = np.array([r["success"] for r in sel if r["rank"] == 1])
            pooled.append(f"| {proto} | {method} | {rate(one)} | "
                          f"{rate(np.array([r['success'] for r in sel]))} |")
    st = STRESS
    lines = [f"Grasp choosers on the same LoCoMo candidates (every feasible one, collision-tested "
             f"exhaustively), {cfg.gripper.name}; {args.top_k} grasps per chooser x {args.trials} trials, "
             "trial 0 nominal, the others with seeded pose noise, the same offsets for every chooser. "
             f"Protocols: default = grip {cfg.physics.grip_force:g} N, pad friction "
             f"{cfg.physics.pad_friction:g}, +-{cfg.position_noise * 1e3:g} mm / "
             f"{cfg.rotation_noise_deg:g} deg; stress = grip "
             f"{st['grip_force']:g} N (the 2F-85's least), pad friction {st['pad_friction']:g} (LoCoMo's own "
             f"friction-cone assumption), +-{st['position_noise'] * 1e3:g} mm / "
             f"{st['rotation_noise_deg']:g} deg. "
             f"Random seed {args.seed}; centroid chooser sigma {args.sigma * 1e3:g} mm; top-down cost "
             f"tilt(rad) + distance to the cloud's centroid / {CENTROID_SCALE * 1e3:g} mm. C MuJoCo "
             f"{mujoco.__version__} rollout, JAX {jax.__version__} ({jax.default_backend()}).",
             "",
             "| object | protocol | feasible candidates | chooser | success@1 (rank-1 trials) | success@k (all trials) | failures (collision / empty / slip / drop) | grasps shared with LoCoMo's k | chosen grasps (mean) | mean LoCoMo R |",  # noqa: E501 (a table row)
             "|---|---|---|---|---|---|---|---|---|---|",
             *tables["choosers"], "",
             f"All {len(args.objects)} objects together (trials of different grasps of one chooser are "
             "not independent: 5 grasps per object):", "",
             "| protocol | chooser | success@1 | success@k |", "|---|---|---|---|", *pooled, "",
             "Base rate: `--pool` feasible candidates drawn uniformly (seeded apart from the random "
             "chooser), each tried at its nominal pose and once with the protocol's noise; the split is "
             "at the median LoCoMo score of the draw, over the noisy trials.", "",
             "| object | protocol | drawn | success, nominal | success, noisy | noisy failures (collision / empty / slip / drop) | noisy success, upper half of R | noisy success, lower half of R | mean R held / failed (noisy) |",  # noqa: E501 (a table row)
             "|---|---|---|---|---|---|---|---|---|",
             *tables["pool"], "",
             f"Total {total:.0f} s on {os.cpu_count()} cores (load average {load0:.1f} at the start, "
             f"{os.getloadavg()[0]:.1f} at the end); one row per trial in grasp_baselines.csv."]
    with atomic_open(RESULTS / "grasp_baselines.csv", "w") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    save_results("grasp_baselines", lines)
