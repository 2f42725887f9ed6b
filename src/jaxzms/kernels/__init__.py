"""The JAX kernels: pure functions of fixed-shape arrays and masks; they jit and vmap.

Nothing here imports sim, io, viewer or cli.
"""

__all__ = [  # the submodules
    "ball_grad", "camera", "cellgrid", "checks", "fused_walk", "hashing", "locomo", "neighbours",
    "normals", "occupancy", "overflow", "voxel", "warp_voxel", "warp_walk", "zms"
]
