"""TSDF fusion timed against its peers on the same device, same views, same run (issue 34, item 4).

Views: a 3 cm sphere on the bench (analytic depth, the D435's 640 x 480 intrinsics), six views
from a ring 0.3 m away; the grid: `TsdfConfig()`'s box and voxel (160 x 160 x 96 at 1.5 mm).
Rows:
  jaxzms       `kernels.tsdf.integrate` (jit, one world), then `extract_surface`
  jaxzms xB    the same vmapped over B worlds (per world)
  torch        the same projective TSDF (nearest pixel, constant weights) written in PyTorch on
               the same device: the strongest hand-written peer where Open3D is missing
  open3d       Open3D's `t.geometry.VoxelBlockGrid` integrate (CUDA:0 on a GPU, else CPU:0) and
               `extract_point_cloud`, where open3d imports
Each time is the median of --repeats warm calls (the first call's compile reported apart).

Usage: python experiments/bench_tsdf.py [--quick] [--batch 64] [--repeats 20]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxzms.cloud.pipeline import CloudConfig, TsdfConfig
from jaxzms.kernels import tsdf

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from oracles import look_at  # noqa: E402  (the tests' camera pose: one copy)

CENTRE = np.array([0.40, 0.0, 0.03])
RADIUS = 0.03


def sphere_depth(pose, k):
    u, v = np.meshgrid(np.arange(k.width, dtype=float), np.arange(k.height, dtype=float))
    ray = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], -1)
    d = ray @ pose[:3, :3].T
    oc = pose[:3, 3] - CENTRE
    a, b = np.sum(d * d, -1), 2 * d @ oc
    disc = b * b - 4 * a * (oc @ oc - RADIUS**2)
    s = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
    with np.errstate(divide="ignore", invalid="ignore"):
        bench = np.where(d[..., 2] < 0, -pose[2, 3] / d[..., 2], 0.0)
    return np.where(disc > 0, s, bench).astype(np.float32)


def views(k, n=6):
    poses = []
    for i in range(n):
        el, az = np.radians(60 if i % 2 else 35), 2 * np.pi * i / n
        eye = CENTRE + 0.3 * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        poses.append(look_at(eye, CENTRE))
    poses = np.stack(poses)
    return np.stack([sphere_depth(p, k) for p in poses]), poses


def timed(fn, repeats, sync):
    t0 = time.perf_counter()
    sync(fn())
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        sync(fn())
        times.append(time.perf_counter() - t0)
    return first, float(np.median(times))


def jax_rows(depth, poses, k, cfg, grid, batch, repeats):
    sync = jax.block_until_ready
    d, p = jax.device_put(depth), jax.device_put(poses.astype(np.float32))
    integ = jax.jit(lambda d, p: tsdf.integrate(d, p, k, grid, trunc=cfg.trunc))
    extract = jax.jit(lambda v: tsdf.extract_surface(v, grid, max_points=cfg.max_points,
                                                     max_jump=cfg.trunc))
    rows = []
    first, warm = timed(lambda: integ(d, p), repeats, sync)
    vol = integ(d, p)
    f2, w2 = timed(lambda: extract(vol), repeats, sync)
    surf = extract(vol)
    rows.append(("jaxzms", 1, first, warm, w2, int(surf.count)))
    if batch > 1:
        db, pb = jnp.broadcast_to(d, (batch, *d.shape)), jnp.broadcast_to(p, (batch, *p.shape))
        integ_b = jax.jit(jax.vmap(lambda d, p: tsdf.integrate(d, p, k, grid, trunc=cfg.trunc)))
        extract_b = jax.jit(jax.vmap(lambda v: tsdf.extract_surface(v, grid, max_points=cfg.max_points,
                                                                    max_jump=cfg.trunc)))
        first, warm = timed(lambda: integ_b(db, pb), max(2, repeats // 4), sync)
        volb = integ_b(db, pb)
        _, w2 = timed(lambda: extract_b(volb), max(2, repeats // 4), sync)
        rows.append((f"jaxzms x{batch}", batch, first, warm / batch, w2 / batch,
                     int(extract_b(volb).count[0])))
    return rows


def torch_row(depth, poses, k, cfg, grid, repeats):
    try:
        import torch
    except ImportError:
        return None
    dev = "cuda" if torch.cuda.is_available() else "cpu"
    nx, ny, nz = grid.shape
    axes = [torch.arange(n, device=dev, dtype=torch.float32) for n in (nx, ny, nz)]
    ix, iy, iz = torch.meshgrid(*axes, indexing="ij")
    origin = torch.tensor(np.asarray(grid.origin), device=dev, dtype=torch.float32)
    centres = torch.stack([ix, iy, iz], -1).reshape(-1, 3) * grid.voxel + origin + 0.5 * grid.voxel
    d = torch.tensor(depth, device=dev)
    p = torch.tensor(poses, device=dev, dtype=torch.float32)

    def integrate():
        t = torch.zeros(centres.shape[0], device=dev)
        w = torch.zeros_like(t)
        for v in range(d.shape[0]):
            q = (centres - p[v, :3, 3]) @ p[v, :3, :3]
            z = q[:, 2]
            zs = torch.where(z > 0, z, torch.ones_like(z))
            u = torch.round(k.fx * q[:, 0] / zs + k.cx).long()
            vv = torch.round(k.fy * q[:, 1] / zs + k.cy).long()
            inside = (z > 0) & (u >= 0) & (u < k.width) & (vv >= 0) & (vv < k.height)
            dm = d[v][vv.clamp(0, k.height - 1), u.clamp(0, k.width - 1)]
            meas = dm > 0
            s = torch.where(meas, dm, torch.zeros_like(dm)) - z
            seen = (inside & meas & (s >= -cfg.trunc)).float()
            total = w + seen
            t = torch.where(seen > 0, (w * t + seen * s.clamp(max=cfg.trunc)) / total.clamp(min=1e-9), t)
            w = total
        return t

    def sync(_):
        if dev == "cuda":
            torch.cuda.synchronize()

    first, warm = timed(integrate, repeats, sync)
    return ("torch", 1, first, warm, float("nan"), -1, dev)


def open3d_row(depth, poses, k, cfg, repeats):
    try:
        import open3d as o3d
        import open3d.core as o3c
    except ImportError:
        return None
    dev = o3c.Device("CUDA:0") if o3c.cuda.is_available() else o3c.Device("CPU:0")
    intr = o3c.Tensor([[k.fx, 0, k.cx], [0, k.fy, k.cy], [0, 0, 1]], o3c.float64)
    images = [o3d.t.geometry.Image(o3c.Tensor(dv)).to(dev) for dv in depth]
    extr = [o3c.Tensor(np.linalg.inv(pv), o3c.float64) for pv in poses]
    mult = cfg.trunc / cfg.voxel

    def integrate():
        vbg = o3d.t.geometry.VoxelBlockGrid(attr_names=("tsdf", "weight"),
                                            attr_dtypes=(o3c.float32, o3c.float32),
                                            attr_channels=((1), (1)), voxel_size=cfg.voxel,
                                            block_resolution=8, block_count=60000, device=dev)
        for img, e in zip(images, extr):
            blocks = vbg.compute_unique_block_coordinates(img, intr, e, 1.0, 1.0, mult)
            vbg.integrate(blocks, img, intr, e, 1.0, 1.0, mult)
        return vbg

    def sync(_):
        if dev.get_type() == o3c.Device.DeviceType.CUDA:
            o3c.cuda.synchronize()

    first, warm = timed(integrate, repeats, sync)
    vbg = integrate()
    _, w2 = timed(lambda: vbg.extract_point_cloud(), repeats, sync)
    n = len(vbg.extract_point_cloud().point.positions)
    return ("open3d", 1, first, warm, w2, n, str(dev))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 repeats, batch 2 (a CPU check)")
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--repeats", type=int, default=20)
    a = ap.parse_args()
    if a.quick:
        a.repeats, a.batch = 3, 2
    cfg, k = TsdfConfig(), CloudConfig().intrinsics
    grid = tsdf.grid_over_box(cfg.box_lower, cfg.box_upper, cfg.voxel)
    depth, poses = views(k)
    print(f"device: {jax.devices()[0].device_kind} ({jax.default_backend()}), jax {jax.__version__}; "
          f"grid {grid.shape} = {np.prod(grid.shape):,} voxels, {len(depth)} views {k.width}x{k.height}")
    rows = [(*r, jax.default_backend()) for r in jax_rows(depth, poses, k, cfg, grid, a.batch, a.repeats)]
    peers = (torch_row(depth, poses, k, cfg, grid, a.repeats), open3d_row(depth, poses, k, cfg, a.repeats))
    for extra in peers:
        if extra is None:
            continue
        rows.append(extra)
    print("| impl | worlds | device | first call s | integrate ms / world | extract ms / world "
          "| surface points |")
    print("|---|---|---|---|---|---|---|")
    for name, b, first, warm, ext, n, dev in rows:
        print(f"| {name} | {b} | {dev} | {first:.2f} | {warm * 1e3:.2f} | {ext * 1e3:.2f} | {n:,} |")


if __name__ == "__main__":
    main()
