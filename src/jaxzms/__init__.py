"""jaxzms: batched JAX kernels for point clouds and the Zero Moment Shift (ZMS) feature.

The kernels are pure functions of fixed-shape arrays with `valid` masks: they jit and vmap over
leading batch axes, and their entry points do not jit themselves (jit them yourself, as MJX's
callers do; only the ball walks inside them are jitted sub-functions with static tile sizes).
`zms`, `normals` and `voxel` are host helpers (NumPy in and out) that pick capacities
(`jaxzms.cloud.capacity`) and jit for you.
"""

from jaxzms.cloud import shapes
from jaxzms.cloud.capacity import bucket_size, pad_to_bucket
from jaxzms.cloud.drivers import ZmsReport, normals, voxel, zms
from jaxzms.common.compile import enable_compile_cache
from jaxzms.kernels.camera import Intrinsics, deproject_depth, transform_points
from jaxzms.kernels.normals import Normals, estimate_normals
from jaxzms.kernels.overflow import Overflow
from jaxzms.kernels.voxel import VoxelGrid, crop_box, voxel_down_sample
from jaxzms.kernels.zms import ZeroMomentShift, zero_moment_shift

__version__ = "0.1.0"

__all__ = [
    "Intrinsics",
    "Normals",
    "Overflow",
    "VoxelGrid",
    "ZeroMomentShift",
    "ZmsReport",
    "bucket_size",
    "crop_box",
    "deproject_depth",
    "enable_compile_cache",
    "estimate_normals",
    "normals",
    "pad_to_bucket",
    "shapes",
    "transform_points",
    "voxel",
    "voxel_down_sample",
    "zero_moment_shift",
    "zms",
]
