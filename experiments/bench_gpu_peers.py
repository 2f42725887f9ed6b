"""jaxzms's ZMS and voxel grid against the GPU code a user would write instead, in one run.

Peers (`gpu_peers.py`): Warp's HashGrid neighbour query for the ZMS, torch.unique + index_add_
for the voxel grid, on the same device and the same clouds; every peer result is checked
against ours (counts exact away from ball boundaries, shifts and centroids to float32
rounding). Clouds: a sphere surface, a scene-like cloud (bench plane, two spheres, a cylinder, a
wavy sheet; about 1 point per mm^2, so balls of 100-500 points at rho 4-8 mm), and a batch of
256 small scene clouds (the scan pipeline's shape: ours vmapped in one call, Warp over the
clouds concatenated far apart in one grid). Our time is split into the cell-grid build and the
walk. Times are medians of warm runs, device-synchronised.

Usage:
  python experiments/bench_gpu_peers.py                        # the issue-18 set (GPU)
  python experiments/bench_gpu_peers.py --quick                # small sizes (CPU smoke run)
"""

from __future__ import annotations

import argparse
import datetime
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
from jaxzms.kernels import cellgrid, neighbours, voxel  # noqa: E402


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


def zms_rows(name: str, pts: np.ndarray, radius: float, repeats: int, zms_fn, grid_fn, device: str):
    """Our ZMS (whole, and its cell-grid build alone) and Warp's on one cloud, checked."""
    dev = jax.device_put(pts)
    use = jnp.ones(len(pts), bool)
    cap = capacity.cell_capacity_for(pts, radius)
    _, ours = timed(lambda: zms_fn(dev, radius, cell_capacity=cap), repeats)
    _, grid = timed(lambda: grid_fn(dev, use, radius), repeats)
    res = jax.device_get(zms_fn(dev, radius, cell_capacity=cap))
    row = {"work": f"ZMS {name}", "points": len(pts), "param": f"rho {radius * 1e3:g} mm",
           "mean_ball": float(res.count.mean()), "jaxzms_ms": ours * 1e3, "cell_grid_ms": grid * 1e3}
    if not gpu_peers.warp_available():
        return row
    peer = gpu_peers.WarpZms(pts, device)
    _, peer_s = warp_sync_timed(lambda: peer(radius), repeats)
    shift, count = peer(radius).sync().result()
    return {**row, "peer": "Warp HashGrid", "peer_ms": peer_s * 1e3, "speed_vs_peer": peer_s / ours,
            "count_mismatch": int((count != res.count).sum()),
            "max_shift_diff_m": float(np.abs(shift - res.shift)[count == res.count].max())}


def batch_rows(clouds: list[np.ndarray], radius: float, repeats: int, device: str):
    """256 small clouds: ours vmapped in one call; Warp over them side by side in one grid (on a
    lattice 0.5 m apart around the origin, so float32 keeps their coordinates to 1e-7 m)."""
    batch = np.stack(clouds)
    cap = capacity.cell_capacity_for(batch, radius)
    fn = jax.jit(jax.vmap(lambda p: jaxzms.zero_moment_shift(p, radius, cell_capacity=cap)))
    dev = jax.device_put(batch)
    _, ours = timed(lambda: fn(dev), repeats)
    res = jax.device_get(fn(dev))
    if not gpu_peers.warp_available():
        return {"work": f"ZMS {len(clouds)} clouds", "points": int(batch[..., 0].size),
                "param": f"rho {radius * 1e3:g} mm", "mean_ball": float(res.count.mean()),
                "jaxzms_ms": ours * 1e3}
    side = int(np.ceil(len(clouds) ** (1 / 3)))
    lattice = np.stack(np.unravel_index(np.arange(len(clouds)), (side,) * 3), 1) - side // 2
    offsets = (0.5 * lattice).astype(np.float32)[:, None, :]
    peer = gpu_peers.WarpZms((batch + offsets).reshape(-1, 3), device)
    _, peer_s = warp_sync_timed(lambda: peer(radius), repeats)
    shift, count = peer(radius).sync().result()
    count = count.reshape(batch.shape[:2])
    same = count == res.count
    return {"work": f"ZMS {len(clouds)} clouds", "points": int(batch[..., 0].size),
            "param": f"rho {radius * 1e3:g} mm", "mean_ball": float(res.count.mean()),
            "jaxzms_ms": ours * 1e3, "peer": "Warp HashGrid, all in one grid", "peer_ms": peer_s * 1e3,
            "speed_vs_peer": peer_s / ours,
            "count_mismatch": int((~same).sum()),
            "max_shift_diff_m": float(np.abs(shift.reshape(batch.shape) - res.shift)[same].max())}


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
            "mean_ball": "", "jaxzms_ms": ours * 1e3, "peer": "torch.unique + index_add_",
            "peer_ms": peer_s * 1e3, "speed_vs_peer": peer_s / ours,
            "count_mismatch": abs(int(res.count) - int(m)), "max_shift_diff_m": diff}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small sizes, for a CPU smoke run")
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = ap.parse_args()
    env = environment()
    device = "cuda" if jax.default_backend() == "gpu" else "cpu"
    sizes = (40_000, 36_680, 8, 200_000) if args.quick else (1_000_000, 36_680, 256, 5_529_600)
    big, small, batch, vox_big = sizes
    repeats = 3 if args.quick else args.repeats
    zms_fn = jax.jit(jaxzms.zero_moment_shift, static_argnames="cell_capacity")
    grid_fn = jax.jit(cellgrid.build_cell_grid)
    vox_fn = jax.jit(jaxzms.voxel_down_sample)
    rows = []

    def add(row):
        rows.append(row)
        print(" | ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()),
              flush=True)

    clouds = (("sphere", surface_cloud(big)), ("scene", scene_cloud(big)), ("scene", scene_cloud(small)))
    for name, pts in clouds:
        for radius in (0.004, 0.008):
            add(zms_rows(f"{name} {len(pts):,}", pts, radius, repeats, zms_fn, grid_fn, device))
    add(batch_rows([scene_cloud(40_000, seed=s) for s in range(batch)], 0.004, repeats, device))
    sphere = surface_cloud(vox_big)
    for name, pts, leaf in (("sphere", sphere, 0.0005), ("sphere", sphere, 0.001),
                            ("scene", scene_cloud(big), 0.004)):
        add(voxel_rows(f"{name} {len(pts):,}", pts, leaf, repeats, vox_fn))
    cols = ["work", "points", "param", "mean_ball", "jaxzms_ms", "cell_grid_ms", "peer", "peer_ms",
            "speed_vs_peer", "count_mismatch", "max_shift_diff_m"]
    import torch

    warp = __import__("warp") if gpu_peers.warp_available() else type("absent", (), {"__version__": "absent"})
    walk = f"{neighbours.walk_backend(big)}_{voxel.voxel_backend()}"
    md = markdown_table(f"Measured {datetime.date.today().isoformat()} on {env['device']} "
                        f"({env['backend']}), jax {env['jax']}, walk_voxel `{walk}`, warp {warp.__version__}"
                        f", torch "
                        f"{torch.__version__}; medians of {repeats} warm runs. speed_vs_peer > 1: jaxzms "
                        "faster.", cols, rows)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"bench_gpu_peers_{env['device'].replace(' ', '_')}_{walk}.md").write_text(md)
    print()
    print(md)


if __name__ == "__main__":
    main()
