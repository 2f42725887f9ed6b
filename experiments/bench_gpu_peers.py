"""jaxzms's ZMS and voxel grid against the GPU code a user would write instead, in one run.

Peers (`gpu_peers.py`): Warp's HashGrid neighbour query for the ZMS, torch.unique + index_add_
for the voxel grid, on the same device and the same clouds; every peer result is checked
against ours (counts exact away from ball boundaries, shifts and centroids to float32
rounding). Clouds: a sphere surface, a scene-like cloud (bench plane, two spheres, a cylinder, a
wavy sheet; about 1 point per mm^2, so balls of 100-500 points at rho 4-8 mm), and a batch of
256 small scene clouds (the scan pipeline's shape: ours vmapped in one call, Warp over the
clouds concatenated far apart in one grid).

Every ball walk of `--impls` runs side by side in this one process on each cloud (the whole
jitted `zero_moment_shift`, `impl=` each; JAXZMS_WALK is ignored here, since it would override
them), with the builds alone beside them: `cell_grid_ms` (the fixed-slot grid of the fused and
warp walks), `sorted_build_ms` (warp_sorted's counting sort), `stable_build_ms` (its
argsort variant, `sort="stable"`), `dense_build_ms` / `lean_build_ms` (the builds of the
warp_sorted_dense / _lean variants, where they are among the walks) and `sorted_walk_only_ms`
(warp_sorted's walk kernel alone on a built grid; `ilp_walk_only_ms` / `split_walk_only_ms` the
unrolled / split kernels on the same grid, where those variants are among the walks). A first
row, "fixed costs", times a jitted XLA op on one float and one and three chained
`wp.jax_kernel` calls (the FFI's cost per Warp call is the difference). Times are medians of
`--repeats` warm runs, each synchronised (block_until_ready, wp.synchronize_device) after one
warm-up call; each row is printed as soon as it is measured, so a run cut short keeps what it
had.

Usage:
  python experiments/bench_gpu_peers.py                        # the issue-18/34 set (GPU)
  python experiments/bench_gpu_peers.py --impls warp_sorted --parts zms,batch   # the key rows first
  python experiments/bench_gpu_peers.py --impls sorted_all --parts zms,batch    # every sorted variant
  python experiments/bench_gpu_peers.py --quick                # small sizes (CPU smoke run)
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
import gpu_peers  # noqa: E402
from bench_kernels import markdown_table, surface_cloud, timed  # noqa: E402

import jaxzms  # noqa: E402
from jaxzms.cloud import capacity  # noqa: E402
from jaxzms.cloud.outputs import environment  # noqa: E402
from jaxzms.kernels import cellgrid, neighbours, voxel, warp_sorted_walk  # noqa: E402
from jaxzms.kernels.warp_sorted_variants import VARIANTS  # noqa: E402

PARTS = ("zms", "batch", "voxel")


def scene_cloud(n: int, seed: int = 0) -> np.ndarray:
    """About n points at ~1 per mm^2 (for n near 1 M): a bench plane, two spheres, a cylinder and
    a wavy sheet, each sampled uniformly over its area, scaled so the spacing holds at any n."""
    rng = np.random.default_rng(seed)
    s = (n / 1_000_000) ** 0.5  # lengths scale with sqrt(n) at fixed density
    parts = []

    def add(k, pts):
        parts.append(pts[:k])

    k = n // 5
    add(k, np.c_[rng.uniform(0, 0.6 * s, k), rng.uniform(-0.3 * s, 0.3 * s, k), np.zeros(k)])
    for centre, r in (((0.15, -0.1, 0.08), 0.08), ((0.45, 0.12, 0.05), 0.05)):
        v = rng.normal(size=(k, 3))
        add(k, np.asarray(centre) * s + r * s * v / np.linalg.norm(v, axis=1, keepdims=True))
    t, z = rng.uniform(0, 2 * np.pi, k), rng.uniform(0, 0.2 * s, k)
    add(k, np.c_[0.3 * s + 0.04 * s * np.cos(t), -0.2 * s + 0.04 * s * np.sin(t), z])
    u, w = rng.uniform(0, 0.3 * s, n - 4 * k), rng.uniform(0, 0.3 * s, n - 4 * k)
    add(n - 4 * k, np.c_[0.1 * s + u, 0.05 * s + w, 0.15 * s + 0.01 * s * np.sin(u / (0.02 * s))])
    return np.concatenate(parts).astype(np.float32)


def warp_sync_timed(fn, repeats: int):
    return timed(lambda: fn().sync(), repeats)


def zms_fns(impls):
    """One jitted `zero_moment_shift` per walk, and the builds timed beside them."""
    def zms(impl):
        return jax.jit(lambda p, r, cap: jaxzms.zero_moment_shift(p, r, cell_capacity=cap, impl=impl),
                       static_argnums=2)

    fns = {impl: zms(impl) for impl in impls}
    builds = {"cell_grid_ms": jax.jit(cellgrid.build_cell_grid)}
    if warp_sorted_walk.available():
        ws = warp_sorted_walk
        builds["sorted_build_ms"] = jax.jit(lambda p, u, r: ws.build_sorted_cells(p, u, r))
        builds["stable_build_ms"] = jax.jit(lambda p, u, r: ws.build_sorted_cells(p, u, r, sort="stable"))
        for name in ("dense", "lean"):
            if f"warp_sorted_{name}" in impls:
                variant = VARIANTS[f"warp_sorted_{name}"]
                builds[f"{name}_build_ms"] = jax.jit(lambda p, u, r, v=variant: ws.build_sorted_cells(p, u, r,
                                                                                                    variant=v))
        # the walk kernels alone, on warp_sorted's built grid: the default's, unrolled, split
        builds["sorted_walk_only_ms"] = {}
        if "warp_sorted_ilp" in impls:
            builds["ilp_walk_only_ms"] = {"unroll": 4}
        if "warp_sorted_split" in impls:
            builds["split_walk_only_ms"] = {"split": 3}
    return fns, builds


def stage_rows(repeats: int) -> dict:
    """The fixed costs of a call, on a tiny array: a jitted XLA op (dispatch and sync), and one and
    three chained Warp kernel calls through `wp.jax_kernel` (the FFI's cost per call is the step)."""
    import warp as wp

    wp.config.quiet = True

    @wp.kernel(enable_backward=False)
    def noop(x: wp.array(dtype=float), y: wp.array(dtype=float)):
        i = wp.tid()
        y[i] = x[i] + 1.0

    call = wp.jax_kernel(noop)
    x = jnp.zeros(1, jnp.float32)
    fns = {"xla_op_ms": jax.jit(lambda x: x + 1.0), "warp_call_ms": jax.jit(lambda x: call(x)[0]),
           "warp_3calls_ms": jax.jit(lambda x: call(call(call(x)[0])[0])[0])}
    row = {"work": "fixed costs", "points": 1, "param": "tiny array"}
    for col, fn in fns.items():
        _, t = timed(lambda fn=fn: fn(x), repeats)
        row[col] = t * 1e3
    return row


def checked(row, impls, results, shift, count, same=None):
    """The row with each walk's count mismatches against the peer's (count, shift) and the
    largest shift difference where counts agree."""
    diff = 0.0
    for impl in impls:
        res = results[impl]
        ok = count == res.count
        row[f"{impl}_mismatch"] = int((~ok).sum())
        if ok.any():
            diff = max(diff, float(np.abs(shift - res.shift)[ok].max()))
    row["max_shift_diff_m"] = diff
    return row


def say(text: str) -> None:
    print(text, flush=True)


def zms_rows(name: str, pts: np.ndarray, radius: float, repeats: int, fns, builds, device: str):
    """Every walk's ZMS, each build alone, and Warp's HashGrid on one cloud, checked."""
    dev = jax.device_put(pts)
    use = jnp.ones(len(pts), bool)
    cap = capacity.cell_capacity_for(pts, radius)
    row = {"work": f"ZMS {name}", "points": len(pts), "param": f"rho {radius * 1e3:g} mm"}
    results = {}
    for impl, fn in fns.items():
        first, t = timed(lambda fn=fn: fn(dev, radius, cap), repeats)
        results[impl] = jax.device_get(fn(dev, radius, cap))
        row[f"{impl}_ms"] = t * 1e3
        say(f"  {name} rho {radius * 1e3:g} mm: {impl} {t * 1e3:.4g} ms (first call {first:.3g} s)")
    row["mean_ball"] = float(next(iter(results.values())).count.mean())
    for col, fn in builds.items():
        if isinstance(fn, dict):  # a walk kernel alone, its static arguments
            cells = jax.block_until_ready(warp_sorted_walk.build_sorted_cells(dev, use, radius))
            _, t = timed(lambda fn=fn: warp_sorted_walk.walk_sorted_cells(cells, **fn), repeats)
        else:
            _, t = timed(lambda fn=fn: fn(dev, use, radius), repeats)
        row[col] = t * 1e3
    if not gpu_peers.warp_available():
        return row
    peer = gpu_peers.WarpZms(pts, device)
    _, peer_s = warp_sync_timed(lambda: peer(radius), repeats)
    shift, count = peer(radius).sync().result()
    row.update(peer="Warp HashGrid", peer_ms=peer_s * 1e3)
    say(f"  {name} rho {radius * 1e3:g} mm: Warp HashGrid {peer_s * 1e3:.4g} ms")
    return checked(row, fns, results, shift, count)


def batch_rows(clouds: list[np.ndarray], radius: float, repeats: int, impls, device: str):
    """256 small clouds: ours vmapped in one call; Warp over them side by side in one grid (on a
    lattice 0.5 m apart around the origin, so float32 keeps their coordinates to 1e-7 m). Counts
    differ from ours there: translating a cloud rounds its coordinates anew (the row compares
    time)."""
    batch = np.stack(clouds)
    cap = capacity.cell_capacity_for(batch, radius)
    dev = jax.device_put(batch)
    row = {"work": f"ZMS {len(clouds)} clouds", "points": int(batch[..., 0].size),
           "param": f"rho {radius * 1e3:g} mm"}
    results = {}
    for impl in impls:
        fn = jax.jit(jax.vmap(lambda p, impl=impl: jaxzms.zero_moment_shift(p, radius, cell_capacity=cap,
                                                                             impl=impl)))
        first, t = timed(lambda fn=fn: fn(dev), repeats)
        results[impl] = jax.device_get(fn(dev))
        row[f"{impl}_ms"] = t * 1e3
        say(f"  {len(clouds)} clouds: {impl} {t * 1e3:.4g} ms (first call {first:.3g} s)")
    row["mean_ball"] = float(next(iter(results.values())).count.mean())
    if not gpu_peers.warp_available():
        return row
    side = int(np.ceil(len(clouds) ** (1 / 3)))
    lattice = np.stack(np.unravel_index(np.arange(len(clouds)), (side,) * 3), 1) - side // 2
    offsets = (0.5 * lattice).astype(np.float32)[:, None, :]
    peer = gpu_peers.WarpZms((batch + offsets).reshape(-1, 3), device)
    _, peer_s = warp_sync_timed(lambda: peer(radius), repeats)
    shift, count = peer(radius).sync().result()
    row.update(peer="Warp HashGrid, all in one grid", peer_ms=peer_s * 1e3)
    say(f"  {len(clouds)} clouds: Warp HashGrid {peer_s * 1e3:.4g} ms")
    return checked(row, impls, results, shift.reshape(batch.shape), count.reshape(batch.shape[:2]))


def voxel_rows(name: str, pts: np.ndarray, leaf: float, repeats: int, vox_fn):
    """Our voxel grid and torch.unique's on one cloud; centroids matched by voxel."""
    import torch

    device = gpu_peers.torch_device()
    dev = jax.device_put(pts)
    _, ours = timed(lambda: vox_fn(dev, leaf), repeats)
    res = jax.device_get(vox_fn(dev, leaf))
    tpts = torch.tensor(pts, device=device)

    def peer():
        out = gpu_peers.torch_voxel(tpts, leaf)
        gpu_peers.torch_sync(device)
        return out

    _, peer_s = timed(peer, repeats)
    cent, m = peer()
    from scipy.spatial import cKDTree

    # The same voxels in another order: each of our centroids against its nearest torch one.
    diff = float(cKDTree(cent.cpu().numpy()).query(res.points[: int(res.count)])[0].max())
    return {"work": f"voxel grid {name}", "points": len(pts), "param": f"leaf {leaf * 1e3:g} mm",
            "mean_ball": "", "voxel_ms": ours * 1e3, "peer": "torch.unique + index_add_",
            "peer_ms": peer_s * 1e3, "speed_vs_peer": peer_s / ours,
            "count_mismatch": abs(int(res.count) - int(m)), "max_shift_diff_m": diff}


def default_impls() -> str:
    """fused, warp, warp_sorted on a GPU; on a CPU the blocked walk stands in for the fused one
    (Pallas's interpreter would take minutes) and the Warp walks run on Warp's CPU backend."""
    first = "fused" if jax.default_backend() == "gpu" else "blocked"
    return ",".join([first] + (["warp", "warp_sorted"] if warp_sorted_walk.available() else []))


SORTED_WALKS = ",".join(VARIANTS)
"""`--impls sorted`: warp_sorted and each of its variants (`warp_sorted_variants.VARIANTS`)."""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small sizes, for a CPU smoke run")
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--impls", default=None, help="ball walks, comma-separated (default: see default_impls; "
                    "sorted_all: warp_sorted and all its variants)")
    ap.add_argument("--parts", default=",".join(PARTS), help=f"which rows, comma-separated, of {PARTS}")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = ap.parse_args()
    if os.environ.pop(neighbours.WALK_ENV, None):
        say(f"{neighbours.WALK_ENV} ignored: --impls picks the walks")
    impls = [i for i in (args.impls or default_impls()).replace("sorted_all", SORTED_WALKS).split(",") if i]
    parts = [p for p in args.parts.split(",") if p]
    for i in impls:
        neighbours.walk_backend(0, i)  # a walk that cannot run here fails now, not after an hour
    env = environment()
    device = "cuda" if jax.default_backend() == "gpu" else "cpu"
    sizes = (40_000, 36_680, 8, 200_000) if args.quick else (1_000_000, 36_680, 256, 5_529_600)
    big, small, batch, vox_big = sizes
    repeats = 3 if args.quick else args.repeats
    say(f"bench_gpu_peers on {env['device']} ({env['backend']}): walks {impls}, parts {parts}, "
        f"{repeats} repeats")
    rows = []

    def add(row):
        rows.append(row)
        say(" | ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()))

    if "zms" in parts and warp_sorted_walk.available():
        add(stage_rows(repeats))
    if "zms" in parts:
        fns, builds = zms_fns(impls)
        for name, pts in (("sphere", surface_cloud(big)), ("scene", scene_cloud(big))):
            for radius in (0.004, 0.008):
                add(zms_rows(f"{name} {len(pts):,}", pts, radius, repeats, fns, builds, device))
        pts = scene_cloud(small)
        for radius in (0.004, 0.008):
            add(zms_rows(f"scene {len(pts):,}", pts, radius, repeats, fns, builds, device))
    if "batch" in parts:
        add(batch_rows([scene_cloud(40_000, seed=s) for s in range(batch)], 0.004, repeats, impls, device))
    if "voxel" in parts:
        voxel_part(vox_big, big, repeats, add)
    tag = "_".join(([*impls] if {"zms", "batch"} & set(parts) else [])
                   + ([f"voxel-{voxel.voxel_backend()}"] if "voxel" in parts else []))
    card = env["device"].replace(" ", "_")
    write_table(rows, impls, repeats, env, args.out / f"bench_gpu_peers_{card}_{tag}.md")


def voxel_part(vox_big: int, big: int, repeats: int, add) -> None:
    """The voxel grid rows (torch's peer; skipped where torch is not installed)."""
    import importlib.util

    if importlib.util.find_spec("torch") is None:
        say("voxel rows skipped: torch is not installed")
        return
    vox_fn = jax.jit(jaxzms.voxel_down_sample)
    sphere = surface_cloud(vox_big)
    for name, pts, leaf in (("sphere", sphere, 0.0005), ("sphere", sphere, 0.001),
                            ("scene", scene_cloud(big), 0.004)):
        add(voxel_rows(f"{name} {len(pts):,}", pts, leaf, repeats, vox_fn))


def write_table(rows, impls, repeats: int, env: dict, path: Path) -> None:
    """The Markdown table of every row, printed and written to `path` (nothing without rows)."""
    if not rows:
        return
    sorted_impls = [i for i in impls if i in VARIANTS]
    for row in rows:
        for impl in sorted_impls:
            if "peer_ms" in row and f"{impl}_ms" in row and row["work"].startswith("ZMS"):
                row[f"{impl}_speed_vs_peer"] = row["peer_ms"] / row[f"{impl}_ms"]
    cols = ["work", "points", "param", "mean_ball", *(f"{i}_ms" for i in impls), "voxel_ms", "cell_grid_ms",
            "sorted_build_ms", "stable_build_ms", "dense_build_ms", "lean_build_ms", "sorted_walk_only_ms",
            "ilp_walk_only_ms", "split_walk_only_ms",
            "xla_op_ms", "warp_call_ms", "warp_3calls_ms", "peer", "peer_ms",
            *(f"{i}_speed_vs_peer" for i in sorted_impls), *(f"{i}_mismatch" for i in impls),
            "max_shift_diff_m"]
    cols = [c for c in cols if any(c in r for r in rows)]
    import importlib.util

    versions = []
    for mod in ("warp", "torch"):
        versions.append(f"{mod} {__import__(mod).__version__ if importlib.util.find_spec(mod) else 'absent'}")
    caption = (f"Measured {datetime.date.today().isoformat()} on {env['device']} ({env['backend']}), jax "
               f"{env['jax']}, voxel `{voxel.voxel_backend()}`, {', '.join(versions)}; medians of {repeats} "
               "warm runs. *_mismatch: counts unlike the peer's; speed_vs_peer > 1: jaxzms faster.")
    md = markdown_table(caption, cols, rows)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(md)
    say("")
    say(md)


if __name__ == "__main__":
    main()
