"""The GPU code a user would write instead of jaxzms: Warp's HashGrid ZMS, torch.unique voxel grid.

Both follow their libraries' own examples, so they are the fair peers of `jaxzms.zero_moment_shift`
and `jaxzms.voxel_down_sample` on the same device:

- Warp: `wp.HashGrid(dim, dim, dim)`, `build(points, radius)`, then one thread per point walks
  `wp.hash_grid_query` / `wp.hash_grid_query_next` and sums the points within rho (closed ball,
  the point included), as Warp's `example_sph` / `example_dem` neighbour loops do.
- torch: floor(p * (1 / leaf)) keys in float32 (PCL's arithmetic) -> one int64 key ->
  `torch.unique(return_inverse=True, return_counts=True)` -> `index_add_` / counts.

They run on "cuda" where it exists and on the CPU otherwise (tests check them against NumPy).
"""

from __future__ import annotations

import functools

import numpy as np


def warp_available() -> bool:
    """Whether warp-lang imports here (the Warp peer is skipped where it does not)."""
    import importlib.util

    return importlib.util.find_spec("warp") is not None


@functools.cache
def _warp():
    import warp as wp

    wp.config.quiet = True
    wp.init()

    @wp.kernel
    def zms_kernel(grid: wp.uint64, points: wp.array(dtype=wp.vec3), radius: float,
                   shift: wp.array(dtype=wp.vec3), count: wp.array(dtype=wp.int32)):
        tid = wp.tid()
        i = wp.hash_grid_point_id(grid, tid)
        x = points[i]
        r2 = radius * radius
        acc = wp.vec3(0.0, 0.0, 0.0)
        n = int(0)  # noqa: UP018 (Warp: a mutable loop variable)
        query = wp.hash_grid_query(grid, x, radius)
        j = int(0)  # noqa: UP018
        while wp.hash_grid_query_next(query, j):
            d = points[j] - x
            if wp.dot(d, d) <= r2:
                acc += d
                n += 1
        shift[i] = acc / float(wp.max(n, 1))
        count[i] = n

    return wp, zms_kernel


class WarpZms:
    """ZMS of one cloud by Warp's HashGrid, reusable across calls (grid and buffers kept).

    Args:
      points: (N, 3) float32, metres.
      device: "cuda" or "cpu".
      grid_dim: hash grid cells per axis (Warp's examples use 128).
    """

    def __init__(self, points: np.ndarray, device: str, grid_dim: int = 128):
        wp, self.kernel = _warp()
        self.wp, self.device = wp, device
        self.points = wp.array(np.ascontiguousarray(points, np.float32), dtype=wp.vec3, device=device)
        self.grid = wp.HashGrid(grid_dim, grid_dim, grid_dim, device=device)
        self.shift = wp.zeros(len(points), dtype=wp.vec3, device=device)
        self.count = wp.zeros(len(points), dtype=wp.int32, device=device)

    def __call__(self, radius: float):
        """Build the grid at `radius` and run the query kernel (asynchronous; `sync` waits)."""
        self.grid.build(self.points, radius)
        self.wp.launch(self.kernel, dim=self.points.shape[0], device=self.device,
                       inputs=[self.grid.id, self.points, float(radius), self.shift, self.count])
        return self

    def sync(self):
        self.wp.synchronize_device(self.device)
        return self

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """(shift (N, 3), count (N,)) as NumPy."""
        return self.shift.numpy(), self.count.numpy()


def torch_voxel(points, leaf: float):
    """PCL-VoxelGrid centroids by torch.unique: (centroids (M, 3), M) as torch tensors.

    Voxel floor(p * (1.0f / leaf)) in float32 (PCL's arithmetic); the three int64 indices are
    packed into one key with 21 bits each (offset by 2^20), which holds any 2 m workspace down
    to 1 micrometre leaves. Centroid order is torch.unique's (sorted by key), not the input's.
    """
    import torch

    inv = torch.tensor(1.0, dtype=torch.float32, device=points.device) / torch.tensor(
        leaf, dtype=torch.float32, device=points.device)
    idx = torch.floor(points * inv).to(torch.int64) + (1 << 20)
    key = (idx[:, 0] << 42) | (idx[:, 1] << 21) | idx[:, 2]
    uniq, inverse, counts = torch.unique(key, return_inverse=True, return_counts=True)
    sums = torch.zeros((uniq.shape[0], 3), dtype=points.dtype, device=points.device)
    sums.index_add_(0, inverse, points)
    return sums / counts[:, None].to(points.dtype), uniq.shape[0]


def torch_device() -> str:
    import torch

    return "cuda" if torch.cuda.is_available() else "cpu"


def torch_sync(device: str) -> None:
    import torch

    if device == "cuda":
        torch.cuda.synchronize()
