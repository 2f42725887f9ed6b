"""Benchmark the voxel grid and ZMS kernels against cKDTree and Open3D in the same run.

Prints a table and writes it as JSON and markdown to experiments/results/. Times are medians over
--repeats warm runs (jax.block_until_ready); the first call, compile included, is reported
apart. Peers run on all CPU cores of the same machine.

Usage:
  python experiments/bench_kernels.py                       # the issue-2 CPU set: 1 M points
  python experiments/bench_kernels.py --zms-sizes 40000 400000 1000000 --radii 0.004 0.008 \\
      --voxel-sizes 5529600                                 # a GPU set
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import statistics
import sys
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
import jaxzms  # noqa: E402
from jaxzms.cloud import shapes  # noqa: E402
from jaxzms.cloud.outputs import environment  # noqa: E402


def surface_cloud(n: int, seed: int = 0) -> np.ndarray:
    """n points uniformly on a sphere whose area gives ~1.06 mm spacing at 1 M points."""
    radius = 0.3 * (n / 1_000_000) ** 0.5
    return shapes.sphere(n, radius, center=(0.5, 0.0, 0.3), seed=seed)


def markdown_table(caption: str, cols: list[str], rows: list[dict]) -> str:
    """A caption line and a Markdown table of `rows` over `cols` (floats to 4 digits)."""
    def cell(value):
        return f"{value:.4g}" if isinstance(value, float) else str(value)

    lines = [caption, "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(cell(r.get(c, "")) for c in cols) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def timed(fn, repeats: int) -> tuple[float, float]:
    """(first call seconds, median of `repeats` further calls)."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        runs.append(time.perf_counter() - t0)
    return first, statistics.median(runs)


def copy_bandwidth() -> float:
    """Measured device copy rate, bytes read + written per second (256 MiB buffer)."""
    x = jax.numpy.ones((64 * 2**20,), jax.numpy.float32) * 1.5
    f = jax.jit(lambda a: a * 1.0001)
    _, med = timed(lambda: f(x), 10)
    return 2 * x.nbytes / med


def ckdtree_zms(points: np.ndarray, radius: float) -> np.ndarray:
    """The same ZMS by cKDTree ball lists on all cores, then a vectorised mean."""
    from scipy.spatial import cKDTree

    tree = cKDTree(points)
    lists = tree.query_ball_point(points, radius, workers=-1)
    lengths = np.fromiter((len(x) for x in lists), np.int64, len(lists))
    flat = np.concatenate(lists)
    sums = np.add.reduceat(points[flat].astype(np.float64), np.r_[0, np.cumsum(lengths)[:-1]], axis=0)
    return sums / lengths[:, None] - points


def ckdtree_counts(points: np.ndarray, radius: float) -> np.ndarray:
    from scipy.spatial import cKDTree

    return cKDTree(points).query_ball_point(points, radius, workers=-1, return_length=True)


@jax.jit
def _untailed_voxel(points, leaf):
    """The voxel grid as it was before the probe tail: every probe round over all points (the
    insert is swapped while this is traced, once)."""
    import functools
    from unittest import mock

    from jaxzms.kernels import hashing

    with mock.patch.object(hashing, "insert", functools.partial(hashing.insert, tail_fraction=None)):
        return jaxzms.voxel_down_sample(points, leaf)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--zms-sizes", type=int, nargs="+", default=[1_000_000])
    ap.add_argument("--radii", type=float, nargs="+", default=[0.004])
    ap.add_argument("--voxel-sizes", type=int, nargs="+", default=[1_000_000])
    ap.add_argument("--leaves", type=float, nargs="+", default=[0.001, 0.0005])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--peer-repeats", type=int, default=1)
    ap.add_argument("--no-peers", action="store_true")
    ap.add_argument("--peer-max-pairs", type=float, default=3e8,
                    help="skip cKDTree where its neighbour lists would exceed this many entries (memory)")
    ap.add_argument("--voxel-baseline", action="store_true",
                    help="also time the voxel grid with every hash probe round over all points (no tail)")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = ap.parse_args()

    env = environment()
    env["cpu_cores"] = os.cpu_count()
    bandwidth = copy_bandwidth()
    env["copy_GBps"] = bandwidth / 1e9
    print(f"device copy bandwidth {bandwidth / 1e9:.1f} GB/s", flush=True)
    rows = []
    zms_fn = jax.jit(jaxzms.zero_moment_shift, static_argnames="cell_capacity")
    vox_fn = jax.jit(jaxzms.voxel_down_sample)

    def add(row):
        rows.append(row)
        print(" | ".join(f"{k}={v}" for k, v in row.items()), flush=True)

    for n in args.voxel_sizes:
        pts = surface_cloud(n)
        dev = jax.device_put(pts)
        for leaf in args.leaves:
            first, med = timed(lambda: vox_fn(dev, leaf), args.repeats)
            count = int(vox_fn(dev, leaf).count)
            floor = (12 * n + 13 * count) / bandwidth  # points in; centroids + mask out
            row = {"kernel": "voxel grid", "points": n, "param": f"leaf {leaf * 1e3:g} mm", "out": count,
                   "first_s": first, "median_s": med, "Mpts_per_s": n / med / 1e6, "floor_s": floor,
                   "time_over_floor": med / floor}
            if not args.no_peers:
                try:
                    import open3d as o3d

                    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts.astype(np.float64)))
                    _, peer = timed(lambda: pc.voxel_down_sample(leaf), args.peer_repeats)
                    row.update(peer="Open3D voxel_down_sample", peer_s=peer, speedup=peer / med)
                except ImportError:
                    row.update(peer="Open3D not installed")
            add(row)
            if args.voxel_baseline:
                first, med = timed(lambda: _untailed_voxel(dev, leaf), args.repeats)
                add({"kernel": "voxel grid, no probe tail", "points": n, "param": f"leaf {leaf * 1e3:g} mm",
                     "out": int(_untailed_voxel(dev, leaf).count), "first_s": first, "median_s": med,
                     "Mpts_per_s": n / med / 1e6, "floor_s": floor, "time_over_floor": med / floor})

    for n in args.zms_sizes:
        pts = surface_cloud(n)
        dev = jax.device_put(pts)
        for radius in args.radii:
            cap = jaxzms.zms(pts, radius).cell_capacity  # >= the fullest grid cell: every ball exact
            first, med = timed(lambda: zms_fn(dev, radius, cell_capacity=cap), args.repeats)
            res = jax.device_get(zms_fn(dev, radius, cell_capacity=cap))
            floor = 41 * n / bandwidth  # points in; shift, moment, count, overflow out
            row = {"kernel": "ZMS", "points": n, "param": f"rho {radius * 1e3:g} mm",
                   "out": f"{res.count.mean():.1f} nn", "first_s": first, "median_s": med,
                   "Mpts_per_s": n / med / 1e6, "cell_capacity": cap, "floor_s": floor,
                   "time_over_floor": med / floor}
            pairs = float(res.count.sum())
            if pairs > args.peer_max_pairs:
                row.update(peer=f"cKDTree skipped: {pairs:.2g} neighbour pairs > --peer-max-pairs")
            elif not args.no_peers:
                t0 = time.perf_counter()
                ref = ckdtree_zms(pts, radius)
                peer = time.perf_counter() - t0
                t0 = time.perf_counter()
                ckdtree_counts(pts, radius)
                peer_len = time.perf_counter() - t0
                # Balls with a point within 1e-6 relative of the sphere: float32 (ours, PCL's) and
                # float64 (cKDTree) may decide that point differently; compare the others.
                outer, inner = (ckdtree_counts(pts, radius * (1 + s * 1e-6)) for s in (1, -1))
                ambiguous = outer != inner
                clear = ~ambiguous  # no grid cell was cut (cap >= fullest cell): all exact
                err = float(np.abs(ref - res.shift)[clear].max())
                row.update(peer="cKDTree ball lists + mean, all cores", peer_s=peer, speedup=peer / med,
                           ckdtree_counts_only_s=peer_len, max_abs_err_m=err,
                           boundary_balls=int(ambiguous.sum()))
            add(row)

    stamp = datetime.date.today().isoformat()
    args.out.mkdir(parents=True, exist_ok=True)
    tag = f"{env['backend']}_{env['device'].replace(' ', '_')}"
    doc = {"date": stamp, "environment": env, "rows": rows}
    (args.out / f"bench_kernels_{tag}.json").write_text(json.dumps(doc, indent=2))
    cols = ["kernel", "points", "param", "out", "first_s", "median_s", "Mpts_per_s", "floor_s",
            "time_over_floor", "peer", "peer_s", "speedup", "ckdtree_counts_only_s", "max_abs_err_m",
            "boundary_balls"]
    md = markdown_table(f"Measured {stamp} on {env['device']} ({env['backend']}, {env['cpu_cores']} CPU "
                        f"cores), jax {env['jax']}, device copy {env['copy_GBps']:.0f} GB/s (floor = bytes "
                        "in + out / that rate).", cols, rows)
    (args.out / f"bench_kernels_{tag}.md").write_text(md)
    print()
    print(md)


if __name__ == "__main__":
    main()
