"""Time batched LoCoMo ranking: 1 and 64 clutter scenes (8 layouts tiled), first call and warm median.

Usage: python experiments/bench_grasp.py OUT.json
"""
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import jax
import numpy as np
from _common import named_cloud

from jaxzms import grasping as grasp

cfg = grasp.GraspConfig()
t0 = time.perf_counter()
clouds = [named_cloud("clutter", 0.001, seed=s) for s in range(8)]
print("scanned 8 clutters", time.perf_counter() - t0, flush=True)
clouds = [clouds[i % 8] for i in range(64)]
rows = {}
for b in (1, 64):
    t0 = time.perf_counter()
    res = grasp.rank_grasps_batch(clouds[:b], cfg)
    first = time.perf_counter() - t0
    runs = []
    for _ in range(5):
        t0 = time.perf_counter()
        res = grasp.rank_grasps_batch(clouds[:b], cfg)
        runs.append(time.perf_counter() - t0)
    rows[b] = {
        "first_s": first,
        "warm_median_s": statistics.median(runs),
        "features_s": res[0].timings["features_s"],
        "rank_s": res[0].timings["rank_s"],
        "feasible_mean": float(np.mean([r.feasible for r in res])),
        "points_mean": float(np.mean([len(r.cloud) for r in res])),
    }
    print("GRASP", b, rows[b], flush=True)
json.dump({"device": jax.devices()[0].device_kind, "rows": rows}, open(sys.argv[1], "w"), indent=1)
