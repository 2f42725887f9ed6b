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


from jaxzms.common.lazy import submodule_getattr  # noqa: E402

__getattr__ = submodule_getattr(__name__, __all__)
