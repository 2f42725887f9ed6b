"""Time the ball walk behind ZMS and normals: XLA ops vs the fused Pallas kernel, per tile shape.

Prints a table (and writes it to experiments/results/bench_walk_<device>.md): for each cloud
size and radius, the cell-grid build alone, the XLA walk, and the fused walk at each
(block_q, block_c, num_warps), medians of warm runs, with the largest difference from the XLA
walk (sums in metres, counts exactly). The fused kernel needs a GPU (Triton); on CPU the
blocked walk (its block body under lax.map) runs instead, and the fused kernel only with
--interpret.

Usage:
  python experiments/bench_walk.py --sizes 1000000 --radii 0.004 0.008
"""

from __future__ import annotations

import argparse
import datetime
import itertools
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_kernels import markdown_table, surface_cloud, timed  # noqa: E402

from jaxzms.cloud import capacity  # noqa: E402
from jaxzms.cloud.outputs import environment  # noqa: E402
from jaxzms.kernels import cellgrid, neighbours  # noqa: E402
from jaxzms.kernels.fused_walk import blocked_ball_walk, fused_ball_walk  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1_000_000])
    ap.add_argument("--radii", type=float, nargs="+", default=[0.004, 0.008])
    ap.add_argument("--block-q", type=int, nargs="+", default=[32, 64, 128])
    ap.add_argument("--block-c", type=int, nargs="+", default=[16, 32, 64])
    ap.add_argument("--warps", type=int, nargs="+", default=[4])
    ap.add_argument("--second", action="store_true", help="also the second moments (normals)")
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--interpret", action="store_true", help="run the fused kernel interpreted (CPU)")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = ap.parse_args()
    env = environment()
    gpu = jax.default_backend() == "gpu"
    rows = []
    for n, radius in itertools.product(args.sizes, args.radii):
        pts = jax.device_put(surface_cloud(n))
        use = jnp.ones((n,), bool)
        cap = capacity.cell_capacity_for(np.asarray(pts), radius)
        grid_fn = jax.jit(lambda p, u, r: cellgrid.build_cell_grid(p, u, r))
        first, med = timed(lambda: grid_fn(pts, use, radius), args.repeats)
        case = dict(points=n, rho_mm=radius * 1e3, cell_capacity=cap)
        rows.append(dict(case, walk="cell grid only", first_s=first, median_s=med))
        print(rows[-1], flush=True)
        xla_fn = jax.jit(neighbours.xla_ball_walk, static_argnames=("cell_capacity", "second"))
        first, med = timed(lambda: xla_fn(pts, use, radius, cell_capacity=cap, second=args.second),
                           args.repeats)
        ref = jax.device_get(xla_fn(pts, use, radius, cell_capacity=cap, second=args.second))
        xla_med = med
        rows.append(dict(case, walk="xla", first_s=first, median_s=med, mean_nn=float(ref[1].mean())))
        print(rows[-1], flush=True)
        fused = gpu or args.interpret
        # The blocked walk's sequential lax.map suits no GPU: there only the fused kernel runs.
        kinds = (["fused"] if fused else []) + ([] if gpu else ["blocked"])
        for kind, bq, bc, w in itertools.product(kinds,
                                                 args.block_q, args.block_c, args.warps):
            def run():
                if kind == "blocked":
                    return blocked_ball_walk(pts, use, radius, cap, second=args.second, block_q=bq,
                                             block_c=bc)
                return fused_ball_walk(pts, use, radius, cap, second=args.second, block_q=bq, block_c=bc,
                                       num_warps=w, interpret=not gpu)
            label = dict(case, walk=f"{kind} q{bq} c{bc}" + (f" w{w}" if kind == "fused" else ""))
            try:
                first, med = timed(run, args.repeats)
            except Exception as exc:  # a tile shape Triton rejects: report, go on
                rows.append(dict(label, error=f"{type(exc).__name__}: {str(exc)[:200]}"))
                print(rows[-1], flush=True)
                continue
            out = jax.device_get(run())
            sum_err = float(np.abs(out[0] - ref[0]).max())
            count_diff = int(np.abs(out[1] - ref[1]).max())
            rows.append(dict(label, first_s=first, median_s=med, max_sum_diff_m=sum_err,
                             max_count_diff=count_diff, speedup_vs_xla=xla_med / med))
            print(rows[-1], flush=True)
    cols = ["points", "rho_mm", "cell_capacity", "walk", "first_s", "median_s", "speedup_vs_xla", "mean_nn",
            "max_sum_diff_m", "max_count_diff", "error"]
    md = markdown_table(f"Measured {datetime.date.today().isoformat()} on {env['device']} "
                        f"({env['backend']}), jax {env['jax']}; second moments: {args.second}.", cols, rows)
    args.out.mkdir(parents=True, exist_ok=True)
    suffix = "_second" if args.second else ""
    (args.out / f"bench_walk_{env['device'].replace(' ', '_')}{suffix}.md").write_text(md)
    print()
    print(md)


if __name__ == "__main__":
    main()
