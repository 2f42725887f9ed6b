"""The JAX kernels: pure functions of fixed-shape arrays and masks; they jit and vmap.

Nothing here imports sim, io, viewer or cli.
"""

__all__ = [  # the submodules
    "ball_grad", "bench", "camera", "cellgrid", "checks", "fused_walk", "gripper_sweep", "hashing",
    "locomo", "neighbours", "normals", "occupancy", "overflow", "pad_scores", "tsdf", "voxel",
    "warp_sorted_variants", "warp_sorted_walk", "warp_voxel", "warp_walk", "zms"
]
