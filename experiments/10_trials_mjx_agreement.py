"""MJX (impl="jax") against C MuJoCo on soda-can trials chosen to span every outcome.

The best LoCoMo grasp of the scanned can, varied: pad friction 0-1 (around the ~0.035 needed to
lift and shake the 0.37 kg can with 60 N), sideways offsets of 2-6 cm, approaches 4-8 cm too deep
(into the bench), and 7 random turns of up to 15 degrees with 1 cm shifts. Borderline trials
(friction at the threshold, pads at the can's edge, grazing approaches) are where float32 MJX
and float64 C MuJoCo may part ways.

Usage:
  python experiments/10_trials_mjx_agreement.py
Writes experiments/results/trials_mjx_agreement.md.
"""

import time

import mujoco
import numpy as np
from _common import named_cloud, save_results  # noqa: E402

from jaxzms import grasping as grasp  # noqa: E402
from jaxzms.common.rotations import axis_angle_to_matrix  # noqa: E402
from jaxzms.sim import execution as tr  # noqa: E402
from jaxzms.sim import scene_registry  # noqa: E402

if __name__ == "__main__":
    cfg = tr.TrialConfig()
    gs = grasp.rank_grasps(named_cloud("soda_can", 0.001), grasp.GraspConfig(), top_k=1)
    p0, r0 = gs.position[0], gs.rotation[0]
    cases = [(f"pad friction {mu:g}", p0, r0, mu) for mu in (0.0, 0.03, 0.04, 0.06, 0.1, 1.0)]
    cases += [(f"{dy * 100:g} cm sideways", p0 + dy * r0[:, 1], r0, 1.0) for dy in (0.02, 0.03, 0.045, 0.06)]
    cases += [(f"{dz * 100:g} cm too deep", p0 + dz * r0[:, 2], r0, 1.0) for dz in (0.04, 0.06, 0.08)]
    rng = np.random.default_rng(1)
    for k in range(7):
        axis = rng.normal(size=3)
        turn = axis_angle_to_matrix(axis / np.linalg.norm(axis), np.radians(rng.uniform(-15, 15)))
        cases.append((f"random turn {k}", p0 + rng.uniform(-0.01, 0.01, 3), turn @ r0,
                      float(rng.choice([0.05, 0.2, 1.0]))))
    sc = scene_registry.named_scene("soda_can")
    tm = tr.build(sc, cfg)
    args = ([c[1] for c in cases], [c[2] for c in cases], None, cfg)
    rc = tr.run_trials(sc, *args, model=tm, pad_friction=[c[3] for c in cases])
    t0 = time.perf_counter()
    rm = tr.run_trials(sc, *args, model=tm, pad_friction=[c[3] for c in cases], backend="mjx")
    mjx_s = time.perf_counter() - t0
    lines = [f"MJX vs C MuJoCo {mujoco.__version__}, soda can, {len(cases)} trials: agreement "
             f"{tr.agreement(rc, rm):.2f} (C {rc.wall_s:.1f} s, MJX {mjx_s:.0f} s incl. compile, CPU).", "",
             "| trial | pad friction | C MuJoCo | MJX | lift C (m) | lift MJX (m) |", "|---|---|---|---|---|---|"]  # noqa: E501 (a table row)
    for i, c in enumerate(cases):
        lines.append(f"| {c[0]} | {c[3]:g} | {rc.failure[i]} | {rm.failure[i]} | {rc.lift_height_m[i]:.3f} | "
                     f"{rm.lift_height_m[i]:.3f} |")
    save_results("trials_mjx_agreement", lines)
