"""vmap over clouds against a Python loop over the same clouds (issue 36): ZMS, PCA normals and
the gradient of a ZMS loss, B clouds of N points, on this machine's default JAX device.

Rows: each kernel and walk (`impl`: the default "auto" and "xla"), B in --batches. Columns: the
median of --repeats warm calls of a jitted single-cloud function called B times in a Python loop,
of the jitted vmap of it over the B clouds, and their ratio (vmap / loop: <= 1 is the goal).
Clouds: points uniform on spheres (scene-like spacing, ~1 mm at N = 6,144 and r = 2.5 cm),
rho 6 mm. Prints a markdown table and writes it to experiments/results/bench_vmap_<device>.md.

Usage: python experiments/bench_vmap.py [--points 6144] [--batches 4 8] [--repeats 5] [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
import jaxzms  # noqa: E402
from jaxzms.cloud import shapes  # noqa: E402
from jaxzms.io.atomic import atomic_open  # noqa: E402

RADIUS = 0.006


def kernels(impl: str):
    """{name: single-cloud function} for one walk."""
    def zms(p):
        return jaxzms.zero_moment_shift(p, RADIUS, cell_capacity=128, impl=impl).shift

    def normals(p):
        return jaxzms.estimate_normals(p, RADIUS, cell_capacity=128, impl=impl).normal

    def grad(p):
        return jax.grad(lambda q: jnp.sum(zms(q) ** 2))(p)

    return {"zms": zms, "normals": normals, "grad zms": grad}


def median_time(fn, arg, repeats: int) -> float:
    jax.block_until_ready(fn(arg))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(arg))
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=6144)
    ap.add_argument("--batches", type=int, nargs="+", default=[4, 8])
    ap.add_argument("--impls", nargs="+", default=["auto", "xla"])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="1,024 points, batch 2, 2 repeats (a check)")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results")
    args = ap.parse_args(argv)
    if args.quick:
        args.points, args.batches, args.repeats = 1024, [2], 2
    device = jax.devices()[0].device_kind.replace(" ", "_")
    radius = 0.025 * (args.points / 6144) ** 0.5
    rows = []
    args.out.mkdir(parents=True, exist_ok=True)
    for b in args.batches:
        clouds = jnp.asarray(np.stack([shapes.sphere(args.points, radius, seed=s) for s in range(b)]))
        for impl in args.impls:
            for name, fn in kernels(impl).items():
                one, many = jax.jit(fn), jax.jit(jax.vmap(fn))
                loop = median_time(lambda c: [one(x) for x in c], clouds, args.repeats)
                batched = median_time(many, clouds, args.repeats)
                rows.append((name, impl, b, loop, batched))
                print(f"{name:9s} impl={impl:5s} B={b}: loop {1e3 * loop:8.1f} ms  "
                      f"vmap {1e3 * batched:8.1f} ms  vmap/loop {batched / loop:.2f}", flush=True)
                write_table(args, rows, device)  # after every row: a run cut short keeps its rows
    print(write_table(args, rows, device))


def write_table(args, rows, device) -> str:
    """The markdown table of `rows`, written (atomically) to OUT/bench_vmap_<device>.md."""
    lines = [f"vmap over clouds vs a loop, {args.points} points per cloud, rho {RADIUS * 1e3:g} mm, device "
             f"{jax.devices()[0].device_kind} ({jax.default_backend()}), median of {args.repeats}", "",
             "| kernel | impl | clouds | loop ms | vmap ms | vmap / loop |", "|---|---|---|---|---|---|"]
    lines += [f"| {n} | {i} | {b} | {1e3 * lp:.1f} | {1e3 * v:.1f} | {v / lp:.2f} |"
              for n, i, b, lp, v in rows]
    text = "\n".join(lines) + "\n"
    with atomic_open(args.out / f"bench_vmap_{device}.md", "w") as f:
        f.write(text)
    return text

if __name__ == "__main__":
    main()
