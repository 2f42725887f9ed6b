"""Host drivers around the kernels: NumPy in and out, capacities chosen and grown outside jit.

    capacity    fixed capacities allocated on the host, grown on overflow (the jax-md pattern)
    drivers     `zms`, `normals`, `voxel`, `voxel_fields`: exact one-call helpers
    pipeline    depth views -> cloud -> voxel grid -> ZMS, one jitted function batched over worlds
    outputs     the thesis's files, npz and summary.json of a processed cloud
    shapes      uniformly sampled analytic surfaces for demos and analytic checks
"""

__all__ = [  # the submodules
    "capacity", "drivers", "outputs", "pipeline", "shapes"
]


def __getattr__(name: str):
    """`jaxzms.<package>.<submodule>` after `import jaxzms`: a submodule named in `__all__` is
    imported on first access (PEP 562), so `jaxzms.kernels.locomo` works without its own import."""
    if name in __all__:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
