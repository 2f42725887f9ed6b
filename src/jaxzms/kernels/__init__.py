"""The JAX kernels: pure functions of fixed-shape arrays and masks; they jit and vmap.

Nothing here imports sim, io, viewer or cli.
"""

__all__ = [  # the submodules
    "ball_grad", "bench", "camera", "cellgrid", "checks", "fused_walk", "gripper_sweep", "hashing",
    "locomo", "neighbours", "normals", "occupancy", "overflow", "pad_scores", "tsdf", "view_align", "voxel",
    "warp_sorted_variants", "warp_sorted_walk", "warp_voxel", "warp_walk", "zms"
]



def __getattr__(name: str):
    """A submodule of `__all__` imported on first access (PEP 562; the kernels import nothing
    of jaxzms's, so not `jaxzms.common.lazy`)."""
    if name in __all__:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
