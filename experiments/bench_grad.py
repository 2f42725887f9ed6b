"""Gradient against forward time of ZMS and PCA normals, and first-call times of the host helpers.

For each cloud size: the jitted forward `zero_moment_shift(points, rho)` and the jitted
`jax.grad` of sum(shift * w) with respect to the points (the backward is one more walk of the
same cell grid, `jaxzms.kernels.ball_grad`), first call (compile included) and the median of
warm calls; the same for `estimate_normals` (a loss of the curvature). Then the first call of
`jaxzms.zms` in a fresh process, without and with the persistent compile cache warm
(`jaxzms.enable_compile_cache`). Prints Markdown tables (and the device).

Usage:
  python experiments/bench_grad.py                  # 100 k and 1 M points at rho 4 mm
  python experiments/bench_grad.py --sizes 100000 --repeats 3 --no-first-call
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
import jaxzms  # noqa: E402
from jaxzms.cloud import shapes  # noqa: E402
from jaxzms.kernels import neighbours  # noqa: E402


def surface_cloud(n: int, seed: int = 0) -> np.ndarray:
    """n points uniformly on a sphere whose area gives ~1.06 mm spacing at 1 M points (as
    bench_kernels.py)."""
    radius = 0.3 * (n / 1_000_000) ** 0.5
    return shapes.sphere(n, radius, center=(0.5, 0.0, 0.3), seed=seed)


def timed(fn, *args, repeats: int) -> tuple[float, float]:
    """(first call seconds, median of `repeats` further calls)."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        runs.append(time.perf_counter() - t0)
    return first, statistics.median(runs)


def grad_rows(sizes, radius: float, repeats: int) -> list[dict]:
    rows = []
    for n in sizes:
        pts = surface_cloud(n)
        w = np.random.default_rng(0).normal(size=pts.shape).astype(np.float32)
        cap = jaxzms.cloud.capacity.cell_capacity_for(pts, radius)

        def zms_loss(p):
            return jnp.sum(jaxzms.zero_moment_shift(p, radius, cell_capacity=cap).shift * w)

        def normals_loss(p):
            return jnp.sum(jaxzms.estimate_normals(p, radius, cell_capacity=cap).curvature)

        for name, loss, forward in (
            ("zms", zms_loss, lambda p: jaxzms.zero_moment_shift(p, radius, cell_capacity=cap).shift),
            ("normals", normals_loss, lambda p: jaxzms.estimate_normals(p, radius, cell_capacity=cap).normal),
        ):
            f_first, f_warm = timed(jax.jit(forward), pts, repeats=repeats)
            g_first, g_warm = timed(jax.jit(jax.grad(loss)), pts, repeats=repeats)
            rows.append({"kernel": name, "points": n, "rho_m": radius, "walk": neighbours.walk_backend(n),
                         "forward_first_s": f_first, "forward_s": f_warm, "grad_first_s": g_first,
                         "grad_s": g_warm, "grad_over_forward": g_warm / f_warm})
            print(rows[-1], flush=True)
    return rows


FIRST_CALL = """
import time, numpy as np
t0 = time.perf_counter()
import jaxzms
t1 = time.perf_counter()
{cache}
pts = jaxzms.cloud.shapes.sphere(5000, 0.05, seed=0)
t2 = time.perf_counter()
jaxzms.zms(pts, 0.008)
t3 = time.perf_counter()
jaxzms.zms(jaxzms.cloud.shapes.sphere(5100, 0.05, seed=1), 0.008)
t4 = time.perf_counter()
print(t1 - t0, t3 - t2, t4 - t3)
"""


def first_call_rows() -> list[dict]:
    """`import jaxzms`, the first `jaxzms.zms` (5000 points) and a second cloud of 5100 points,
    each in a fresh process: no cache, cache cold (filled by this run), cache warm."""
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for label, cache in (("no cache", ""), ("cache cold", f"jaxzms.enable_compile_cache({folder!r})"),
                             ("cache warm", f"jaxzms.enable_compile_cache({folder!r})")):
            src = str(Path(__file__).resolve().parents[1] / "src")
            out = subprocess.run([sys.executable, "-c", FIRST_CALL.format(cache=cache)], check=True,
                                 capture_output=True, text=True, env={**os.environ, "PYTHONPATH": src})
            imp, first, second = (float(x) for x in out.stdout.split())
            rows.append({"run": label, "import_s": imp, "zms_5000_first_s": first, "zms_5100_next_s": second})
            print(rows[-1], flush=True)
    return rows


def markdown(rows: list[dict]) -> str:
    cols = list(rows[0])

    def cell(v):
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    return "\n".join(lines + ["| " + " | ".join(cell(r[c]) for c in cols) + " |" for r in rows])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[100_000, 1_000_000])
    parser.add_argument("--radius", type=float, default=0.004)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-first-call", action="store_true")
    args = parser.parse_args()
    device = jax.devices()[0]
    print(f"device: {device.device_kind} ({jax.default_backend()}), {os.cpu_count()} CPU cores")
    rows = grad_rows(args.sizes, args.radius, args.repeats)
    print("\n" + markdown(rows))
    if not args.no_first_call:
        print("\n" + markdown(first_call_rows()))


if __name__ == "__main__":
    main()
