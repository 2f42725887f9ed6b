"""Pinhole depth cameras: intrinsics, deprojection and rigid transforms (thesis eq 2.1, 2.2)."""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from jaxzms.kernels.checks import float32_kernel, points_array, positive

# RealSense D435 depth: about 87 x 58 degrees field of view at every listed resolution.
D435_VFOV_DEG = 58.0
D435_RESOLUTIONS = ((1280, 720), (848, 480), (640, 480), (424, 240))


class Intrinsics(NamedTuple):
    """Pinhole intrinsics in pixels; (cx, cy) is the principal point, pixel centres at integers.

    A NamedTuple of Python floats and ints, so it is a static, hashable argument under jit.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float, vfov_deg: float) -> Intrinsics:
        """Intrinsics with the given field of view and a centred principal point."""
        fx = 0.5 * width / math.tan(math.radians(hfov_deg) / 2)
        fy = 0.5 * height / math.tan(math.radians(vfov_deg) / 2)
        return cls(fx, fy, (width - 1) / 2, (height - 1) / 2, int(width), int(height))

    @classmethod
    def d435(cls, width: int = 640, height: int = 480) -> Intrinsics:
        """RealSense D435 depth stream preset (1280x720, 848x480, 640x480 or 424x240).

        Square pixels and a vertical field of view of 58 degrees at every mode, centred
        principal point. At 16:9 this gives about 89 x 58 degrees, as real D435 units report
        (fx ~ 645 px at 1280x720; the datasheet's nominal 87 x 58); 4:3 modes crop the width.
        """
        if (width, height) not in D435_RESOLUTIONS:
            raise ValueError(
                f"(width, height) must be one of the D435 depth modes {D435_RESOLUTIONS}, "
                f"got ({width}, {height})"
            )
        f = 0.5 * height / math.tan(math.radians(D435_VFOV_DEG) / 2)
        return cls(f, f, (width - 1) / 2, (height - 1) / 2, int(width), int(height))

    @property
    def fov_deg(self) -> tuple[float, float]:
        """(horizontal, vertical) field of view in degrees."""
        return (
            math.degrees(2 * math.atan(self.width / (2 * self.fx))),
            math.degrees(2 * math.atan(self.height / (2 * self.fy))),
        )

    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], np.float64)


def pixel_rays(intrinsics: Intrinsics) -> jax.Array:
    """(H*W, 3) float32 ray directions with z = 1 in the optical frame, row-major pixel order."""
    u = jnp.arange(intrinsics.width, dtype=jnp.float32)
    v = jnp.arange(intrinsics.height, dtype=jnp.float32)
    uu, vv = jnp.meshgrid(u, v)  # (H, W)
    x = (uu - intrinsics.cx) / intrinsics.fx
    y = (vv - intrinsics.cy) / intrinsics.fy
    return jnp.stack([x, y, jnp.ones_like(x)], axis=-1).reshape(-1, 3)


@float32_kernel
def deproject_depth(
    depth: ArrayLike,
    intrinsics: Intrinsics,
    *,
    depth_min: float = 0.2,
    depth_max: float = 10.0,
    depth_scale: float = 1.0,
) -> tuple[jax.Array, jax.Array]:
    """Back-project a z-depth image to points in the optical frame (x right, y down, z forward).

    Args:
      depth: (..., H, W) z-depth along the optical axis, in units of `depth_scale` metres
        (1.0 for metres, 0.001 for a RealSense uint16 image in millimetres).
      intrinsics: camera intrinsics matching (H, W).
      depth_min, depth_max: valid range in metres (0.2 m and 10 m: the D435 datasheet).
      depth_scale: metres per depth unit.

    Returns:
      points: (..., H*W, 3) float32 metres; invalid pixels give (0, 0, 0).
      valid: (..., H*W) bool: depth finite, non-zero and inside [depth_min, depth_max].
    """
    shape = np.shape(depth)
    if len(shape) < 2 or shape[-2:] != (intrinsics.height, intrinsics.width):
        raise ValueError(
            f"depth must have shape (..., {intrinsics.height}, {intrinsics.width}) to match "
            f"intrinsics, got {shape}"
        )
    for name, value in (("depth_scale", depth_scale), ("depth_max", depth_max)):
        positive(name, value)
    if not isinstance(depth_min, jax.core.Tracer) and not depth_min >= 0:
        raise ValueError(f"depth_min must be >= 0, got {depth_min!r}")
    z = jnp.asarray(depth).astype(jnp.float32) * jnp.float32(depth_scale)
    z = z.reshape(*shape[:-2], -1)
    valid = jnp.isfinite(z) & (z > 0) & (z >= depth_min) & (z <= depth_max)
    z = jnp.where(valid, z, 0.0)
    points = pixel_rays(intrinsics) * z[..., None]
    return points, valid


@float32_kernel
def transform_points(points: ArrayLike, pose: ArrayLike) -> jax.Array:
    """Apply a 4x4 rigid transform: p' = R p + t (thesis eq 2.1, 2.2).

    Args:
      points: (..., N, 3) float, metres.
      pose: (..., 4, 4) homogeneous transform (frame of `points` -> target frame); leading
        axes broadcast against those of `points`.

    Returns:
      (..., N, 3) float32.
    """
    points = points_array("points", points)
    pose = jnp.asarray(pose, jnp.float32)
    if pose.shape[-2:] != (4, 4):
        raise ValueError(f"pose must have shape (..., 4, 4), got {pose.shape}")
    rotation = pose[..., :3, :3]
    translation = pose[..., None, :3, 3]
    return jnp.einsum("...ij,...nj->...ni", rotation, points) + translation


__all__ = [
    "D435_RESOLUTIONS", "D435_VFOV_DEG", "Intrinsics", "deproject_depth", "pixel_rays",
    "transform_points"
]
