"""Resumable parameter sweeps: ZMS statistics over scenes x (voxel size, rho, near, noise), and
grasp outcomes over scenes x (voxel size, rho), on one process or a Ray cluster.

    store       the resumable group store shared by every sweep (one file per finished group)
    zms_sweep   scans -> clouds -> ZMS statistics per group (`jaxzms sweep`)
    outcome     LoCoMo at each setting, its top-k executed in physics (`jaxzms trial-sweep`)
    ray_cluster groups as Ray tasks, retried on lost workers; the driver writes every file
"""

__all__ = [  # the submodules
    "outcome", "ray_cluster", "store", "zms_sweep"
]


def __getattr__(name: str):
    """`jaxzms.<package>.<submodule>` after `import jaxzms`: a submodule named in `__all__` is
    imported on first access (PEP 562), so `jaxzms.kernels.locomo` works without its own import."""
    if name in __all__:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
