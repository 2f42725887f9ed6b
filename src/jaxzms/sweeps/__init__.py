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


from jaxzms.common.lazy import submodule_getattr  # noqa: E402

__getattr__ = submodule_getattr(__name__, __all__)
