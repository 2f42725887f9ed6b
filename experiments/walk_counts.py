"""Work counts of the sorted ball walk (warp_sorted_walk) on the benchmark clouds, in NumPy: no
timing, only what a GPU would have to do. Per cloud and radius: whether the dense grid fits the
key table (else hashed slots), occupied cells, the ball, the candidates a thread scans (the
pruned rows' runs), and the SIMT cost: a warp of 32 consecutive sorted rows runs each row's loop
for its longest lane, so its iterations are sum over rows of max over lanes. `--split m` counts
cells of side ~rho/m (reach m cells each way, (2m+1)^2 rows of up to 2m+1 cells, pruned per
query as the kernel prunes its 3 x 3 x 3).

Usage: python experiments/walk_counts.py [--n 1000000] [--split 1,2] [--clouds sphere,scene,small]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_gpu_peers import scene_cloud  # noqa: E402
from bench_kernels import surface_cloud  # noqa: E402

MARGIN = 1e-4  # ~ cellgrid's margin (only the cell side's scale matters here)


def table_size(n: int) -> int:
    size = 16
    while size < 2 * n:
        size *= 2
    return max(64, size)


def counts(pts: np.ndarray, rho: float, m: int = 1, lanes: int = 32, dense_factor: int = 1):
    """Work counts of the walk with cells of side rho (1 + MARGIN) / m."""
    n = len(pts)
    side = rho * (1 + MARGIN) / m
    origin = pts.min(0)
    cell = np.floor((pts - origin) / side).astype(np.int64)
    ext = cell.max(0) + 2
    table = table_size(n) * dense_factor
    dense = bool(np.prod(ext.astype(float)) <= 0.999 * table)
    key = cell[:, 0] + ext[0] * (cell[:, 1] + ext[1] * cell[:, 2])
    order = np.argsort(key, kind="stable")
    key, cell, q = key[order], cell[order], pts[order]
    uniq, cnt = np.unique(key, return_counts=True)
    # cumulative count over dense keys via searchsorted over the occupied ones
    def rows_before(k):  # points with key < k
        return np.searchsorted(key, k, side="left")

    r2 = rho * rho
    rel = q - origin - cell * side  # position in own cell, [0, side)
    thread = np.zeros(n, np.int64)
    warp_iters = 0
    nw = (n + lanes - 1) // lanes
    pad = nw * lanes - n
    reads = 0
    for dk in range(-m, m + 1):
        for dj in range(-m, m + 1):
            def gap(r, d):  # distance along an axis to the slab of cell offset d
                if d < 0:
                    return np.maximum(r + (-d - 1) * side, 0)
                if d > 0:
                    return np.maximum((d - 1) * side + side - r, 0)
                return np.zeros_like(r)
            g = gap(rel[:, 1], dj) ** 2 + gap(rel[:, 2], dk) ** 2
            ok = g <= r2
            lo = np.zeros(n, np.int64)
            hi = np.zeros(n, np.int64)
            for d in range(1, m + 1):  # widest reachable x offsets
                lo = np.where(gap(rel[:, 0], -d) ** 2 + g <= r2, -d, lo)
                hi = np.where(gap(rel[:, 0], d) ** 2 + g <= r2, d, hi)
            j, k = cell[:, 1] + dj, cell[:, 2] + dk
            ok &= (j >= 0) & (j < ext[1]) & (k >= 0) & (k < ext[2])
            lo = np.maximum(cell[:, 0] + lo, 0)
            hi = np.minimum(cell[:, 0] + hi, ext[0] - 1)
            base = ext[0] * (j + ext[1] * k)
            length = np.where(ok, rows_before(base + hi + 1) - rows_before(base + lo), 0)
            reads += int(ok.sum()) * 2
            thread += length
            warp_iters += int(np.pad(length, (0, pad)).reshape(nw, lanes).max(1).sum())
    ball = ball_count(q, rho)
    return {"cells_side_mm": side * 1e3, "box_cells": int(np.prod(ext.astype(float))), "table": table,
            "dense": dense, "occupied": len(uniq), "pts_per_cell": n / len(uniq), "ball": ball,
            "cand": thread.mean(), "cand/ball": thread.mean() / ball,
            "lane_iters/query": warp_iters * lanes / n, "simt_eff": thread.sum() / (warp_iters * lanes),
            "start_reads/query": reads / n}


def ball_count(q, rho, sample=20000):
    from scipy.spatial import cKDTree

    idx = np.random.default_rng(0).choice(len(q), min(sample, len(q)), replace=False)
    return float(np.mean([len(b) for b in cKDTree(q).query_ball_point(q[idx], rho)]))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--split", default="1,2")
    ap.add_argument("--clouds", default="sphere,scene,small")
    ap.add_argument("--dense-factor", type=int, default=1)
    args = ap.parse_args()
    clouds = {"sphere": lambda: surface_cloud(args.n), "scene": lambda: scene_cloud(args.n),
              "small": lambda: scene_cloud(36_680)}
    for name in args.clouds.split(","):
        pts = clouds[name]().astype(np.float64)
        for rho in (0.004, 0.008):
            for m in map(int, args.split.split(",")):
                c = counts(pts, rho, m, dense_factor=args.dense_factor)
                print(f"{name} {len(pts):,} rho {rho * 1e3:g} mm m={m}: " + ", ".join(
                    f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in c.items()), flush=True)


if __name__ == "__main__":
    main()
