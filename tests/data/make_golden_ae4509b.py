"""The golden outputs of tests/grasping/test_planner.py, made by the code before the planner (commit ae4509b).

Usage (from a checkout of ae4509b, with jaxzms importable from it):
  git worktree add /tmp/base ae4509b && cd /tmp/base
  PYTHONPATH=src python tests/data/make_golden_ae4509b.py tests/data/golden_ae4509b.json
It writes the grasps of every type and ranker, `grasp_trials.plan_grasps` (locomo, random,
verified), a trial and a trial-sweep row on the soda can, pinch and edge on the gear, then a box
too thin for antipodal pairs at a coarse leaf (rank_grasps finds none; plan_grasps falls back to
FINE, then pinch). This file names the old modules on purpose: it runs against that commit.
"""
# ruff: noqa: E402, E501, E702 (kept as it ran, against ae4509b)
import json
import sys

import numpy as np

from jaxzms import grasp as gr
from jaxzms import grasp_trials as gt
from jaxzms import shapes
from jaxzms.grasping.config import GraspConfig
from jaxzms.sim import scan as sim_scan
from jaxzms.sim import scene_registry
from jaxzms.sim.execution import TrialConfig


def gset(g):
    return {"position": np.round(g.position, 6).tolist(), "width": np.round(g.width, 6).tolist(),
            "score": np.round(g.score, 6).tolist(), "type": [str(t) for t in g.type],
            "feasible": int(g.feasible), "candidates": int(g.candidates), "ranker": g.ranker}

out = {}
sc = scene_registry.named_scene("soda_can")
views, cloud = sim_scan.scan_cloud(sc)
cloud = np.asarray(cloud)
cfg = GraspConfig(top_k=5)
for t in ("antipodal", "rim", "pinch"):
    for r in ("locomo", "random"):
        out[f"rank/{t}/{r}"] = gset(gr.rank_grasps(cloud, cfg, grasp_type=t, ranker=r))
from jaxzms.pipeline import CloudConfig

cc = CloudConfig()
for r in ("locomo", "random"):
    g, info = gt.plan_grasps(cloud, cfg, ranker=r, views=views, cloud_config=cc, seed=3)
    out[f"plan/{r}"] = gset(g)
res = gt.run_grasp_trials(sc, g, TrialConfig(), top_k=2)
s = gt.summarize(res)
out["trial/random"] = {"success": res.success.tolist(), "failure": [str(f) for f in res.failure],
                       "lift": np.round(res.lift_height_m, 4).tolist()}
from jaxzms import outcome_sweep as os_

grp = os_.TrialGroup("soda_can", 0.004, 0.016)
from jaxzms.sim.execution import build

row = os_.run_trial_group(grp, sc, cloud, build(sc, TrialConfig()), TrialConfig(), top_k=2, trials_per_grasp=1, seed=0)
out["trial_sweep"] = {k: (round(v, 6) if isinstance(v, float) else v) for k, v in row.items() if not k.endswith("_s")}
from jaxzms import verified as vf

g, info = gt.plan_grasps(cloud, cfg, ranker="verified", views=views, cloud_config=cc, seed=1,
                         verify=vf.VerifyConfig(candidates=4, trials=1, seed=1))
out["plan/verified"] = gset(g); out["plan/verified"]["predicted"] = info["predicted_success"]
sc2 = scene_registry.named_scene("gear")
_, cloud2 = sim_scan.scan_cloud(sc2)
out["rank/gear/pinch"] = gset(gr.rank_grasps(np.asarray(cloud2), cfg, grasp_type="pinch"))
out["rank/gear/edge"] = gset(gr.rank_grasps(np.asarray(cloud2), cfg, grasp_type="edge"))

# the fallback case
box = shapes.box(8000, (0.05, 0.03, 0.012), center=(0.4, 0.0, 0.006), seed=3)
cfg = gr.GraspConfig(voxel_size=0.006, radius=0.024, top_k=3)
out["fallback/rank"] = gset(gr.rank_grasps(box, cfg))
g, info = gt.plan_grasps(box, cfg, ranker="locomo")
out["fallback/plan"] = {**gset(g), "fine": bool(info.get("fine")), "pinch": bool(info.get("pinch"))}
json.dump(out, open(sys.argv[1], "w"), indent=1)
