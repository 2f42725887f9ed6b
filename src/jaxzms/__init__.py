"""jaxzms: batched JAX kernels for point clouds and the Zero Moment Shift (ZMS) feature.

The kernels are pure functions of fixed-shape arrays with `valid` masks: they jit and vmap over
leading batch axes, and their entry points do not jit themselves (jit them yourself, as MJX's
callers do; only the ball walks inside them are jitted sub-functions with static tile sizes).
`zms`, `normals` and `voxel` are host helpers (NumPy in and out, `jaxzms.cloud.drivers`) that
pick capacities (`jaxzms.cloud.capacity`) and jit for you.

The layers, each a folder importing only those below it: `kernels` and `common` (0), `io` (1),
`cloud` (2), `sim` (3), `grasping` (4), `tasks`, `sweeps`, `viewer` (5), `cli` (6). The grasp
planner every command uses is `jaxzms.grasping.planner.plan`.
"""

from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

from jaxzms.cloud import shapes
from jaxzms.cloud.capacity import bucket_size, pad_to_bucket
from jaxzms.cloud.drivers import ZmsReport, normals, voxel, zms
from jaxzms.common.compile import enable_compile_cache
from jaxzms.kernels.camera import Intrinsics, deproject_depth, transform_points
from jaxzms.kernels.normals import Normals, estimate_normals
from jaxzms.kernels.overflow import Overflow
from jaxzms.kernels.voxel import VoxelGrid, crop_box, voxel_down_sample
from jaxzms.kernels.zms import ZeroMomentShift, zero_moment_shift

try:
    __version__ = _version("jaxzms")
except PackageNotFoundError:  # a source tree on sys.path, not installed
    __version__ = "0+unknown"

__all__ = [
    "__version__",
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

SUBPACKAGES = ("cli", "cloud", "common", "grasping", "io", "kernels", "sim", "sweeps", "tasks", "viewer")
"""The layers (see above): `jaxzms.<layer>` resolves after `import jaxzms`, imported on first use."""


from jaxzms.common.lazy import submodule_getattr  # noqa: E402

__getattr__ = submodule_getattr(__name__, SUBPACKAGES)
