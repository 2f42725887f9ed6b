"""A RealSense D435 depth sensor model: what the scan sees instead of the renderer's exact depth.

    ideal depth (..., H, W) and true camera poses (..., 4, 4)
      -> stereo shadow and invalid band (geometry of the second imager)    `stereo_shadow`
      -> flying pixels at depth discontinuities                          `flying_pixels`
      -> disparity noise                                                 `disparity_noise`
      -> disparity subpixel step, 16-bit depth unit                      `quantize_disparity`,
                                                                         `quantize_depth`
      -> random dropout                                                  `dropout_mask`
      -> shadowed, out-of-band and dropped pixels set to 0 (the z16 stream's "no depth")
      -> reported poses: the true ones times a small per-view error       `perturb_poses`

Everything is pure JAX on fixed shapes, seeded by one PRNG key, batched over any leading axes
(worlds, views) and jit/vmap-able: `config` and `intrinsics` are static (hashable), effects
are switched on and off by plain Python on them, so an effect that is off costs nothing and
`SensorConfig.ideal()` returns its inputs untouched (bit-identical). The key is split into one
stream per effect, so switching one effect off leaves the others' draws unchanged.

Frames: depth is z-depth in the depth camera's optical frame (x right, y down, z forward),
which on a D435 is the LEFT imager's frame (the datasheet's "depth start point" is the left
imager; librealsense's depth -> infrared2 extrinsic translation is (-0.050, 0, 0) m, i.e. the
right imager's centre lies at x = +50 mm in the depth frame, as realsense2_description's
`_d435.urdf.xacro` puts infra2 at y = -0.050 m in camera_link, whose y points left). So the
second imager sits at +x: a surface point is hidden from it by nearer surfaces to its right in
the image, and stereo shadows fall on the LEFT side of foreground objects, as on a real D435.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp

from jaxzms.kernels.camera import Intrinsics
from jaxzms.kernels.checks import at_least, positive

DEPTH_COUNTS_MAX = 65535
"""The largest depth a z16 (uint16) stream can carry, in depth units."""

_STREAMS = 4  # key streams: noise, flying pixels, dropout, pose error (fixed: one effect off
# leaves the others' draws unchanged)


@dataclasses.dataclass(frozen=True)
class SensorConfig:
    """Which D435 effects the scan applies, and their sizes (hashable: static under jit).

    The defaults are the ideal sensor (every effect off); `d435()` switches all on with the
    values below. Numbers marked "model choice" are this project's choice where no datasheet
    number applies; sources were read from Intel's public pages where stated, else cited from
    memory of the documents named.

    Attributes:
      disparity_noise_px: subpixel disparity noise sigma_d, pixels (0: off); depth gets Gaussian
        noise sigma_z = z^2 sigma_d / (fx b), the stereo RMS-error model of Intel's "Tuning
        depth cameras for best performance" (Grunnet-Jepsen, Sweetser, Woodfill), which gives
        ~0.08 px as a D4xx's subpixel RMS on a well-textured target (cited from memory). At 2 m
        and 848 x 480 (fx ~ 424 px) that is ~15 mm, inside the datasheet's <= 2 % at 2 m.
      baseline: stereo baseline b, metres (D435: 50 mm, datasheet). The second imager sits at
        x = +baseline in the depth (left imager) frame.
      depth_unit: the z16 stream's depth unit, metres (0: off). RealSense's default depth scale
        is 1 mm; depth is rounded to whole units, 0 and beyond 65535 units are "no depth".
      disparity_step_px: round disparity fx b / z to this step before depth is formed, pixels
        (0: off); the D4 ASIC reports disparity in 1/32 px subpixel steps (cited from memory;
        the subpixel-linearity white paper discusses the step). Off in `d435()`: at our ranges
        the 1 mm unit is the coarser grid nearly everywhere.
      stereo_shadow: pixels the second imager cannot see because a nearer surface lies on
        their ray to it are invalid (computed from the depth image's geometry, `stereo_shadow`).
      invalid_band: pixels outside the second imager's field of view are invalid: the
        datasheet's "left invalid depth band" (D400 datasheet, section 4, figure "Left Invalid
        Depth Band"), fx b / z pixels wide at the image's left edge.
      flying_prob: probability that a pixel at a depth discontinuity takes a depth between its
        own and its neighbour's (0: off). Model choice (0.5): stereo matching windows that
        straddle an edge mix the two depths ("flying pixels"); no datasheet number.
      flying_jump: a pixel is at a discontinuity when a 4-neighbour's depth differs from its own
        by more than this, metres. Model choice (10 mm: far above the noise at our ranges).
      dropout: probability that a valid pixel reports no depth (0: off). The datasheet's fill
        rate is >= 99 % (cited from memory), so `d435()` drops 1 %.
      pose_sigma: per-axis standard deviation of each view's position error, metres (0: off).
      pose_sigma_rad: per-axis standard deviation of each view's rotation error (the rotation
        vector's components), radians (0: off). Model choice for `d435()`: 1.5 mm and 0.3
        degrees per view, UR5 repeatability (+-0.1 mm, UR5 datasheet) plus hand-eye
        calibration error, which dominates (typical residuals are 1-2 mm, a few tenths of a
        degree). The error is drawn independently per view and applied in the camera frame:
        reported = true @ [R(omega) | t]. A real hand-eye error is one error shared by all views;
        that is not modelled here.

    The D435's IR projector is not modelled: it sits between the two imagers (as I recall the
    figure of projector placements in Intel's "Projectors for D400 Series Depth Cameras"; its
    exact offset was not checked here), and for a viewpoint at 0 < x <= b a
    pixel hidden from it is hidden from the right imager too (its condition d(u') - d(u) >
    (b / x)(u' - u) implies the right imager's d(u') - d(u) > u' - u), so its shadow adds no
    invalid pixel to the stereo shadow.
    """

    disparity_noise_px: float = 0.0
    baseline: float = 0.05
    depth_unit: float = 0.0
    disparity_step_px: float = 0.0
    stereo_shadow: bool = False
    invalid_band: bool = False
    flying_prob: float = 0.0
    flying_jump: float = 0.01
    dropout: float = 0.0
    pose_sigma: float = 0.0
    pose_sigma_rad: float = 0.0

    def __post_init__(self):
        for name in ("disparity_noise_px", "depth_unit", "disparity_step_px", "pose_sigma",
                     "pose_sigma_rad"):
            at_least(name, getattr(self, name))
        positive("baseline", self.baseline)
        positive("flying_jump", self.flying_jump)
        for name in ("flying_prob", "dropout"):
            value = getattr(self, name)
            at_least(name, value)
            if value > 1:
                raise ValueError(f"{name} is a probability: it must be in [0, 1], got {value!r}")

    @classmethod
    def ideal(cls) -> SensorConfig:
        """Every effect off: the scan's depth and poses are the renderer's, bit for bit."""
        return cls()

    @classmethod
    def d435(cls) -> SensorConfig:
        """Every effect on, at the values the class docstring gives and sources."""
        return cls(disparity_noise_px=0.08, depth_unit=0.001, stereo_shadow=True, invalid_band=True,
                   flying_prob=0.5, dropout=0.01, pose_sigma=0.0015, pose_sigma_rad=math.radians(0.3))

    @property
    def is_ideal(self) -> bool:
        """No effect is on (the baseline and flying threshold then do not matter)."""
        return not (self.disparity_noise_px or self.depth_unit or self.disparity_step_px
                    or self.stereo_shadow or self.invalid_band or self.flying_prob or self.dropout
                    or self.pose_sigma or self.pose_sigma_rad)

    @property
    def name(self) -> str:
        """The preset this equals ("ideal", "d435"), or "custom"."""
        if self.is_ideal:
            return "ideal"
        return next((n for n, preset in SENSORS.items() if preset == self), "custom")

    def to_json(self) -> dict:
        """{"name", every field}: what summary.json records."""
        return {"name": self.name, **dataclasses.asdict(self)}


SENSORS: dict[str, SensorConfig] = {"ideal": SensorConfig.ideal(), "d435": SensorConfig.d435()}
"""The sensor presets by name (a CLI's `--sensor ideal|d435`)."""

SensorName = Literal["ideal", "d435"]
"""A preset's name, for a command-line option."""


def sensor_by_name(name: str) -> SensorConfig:
    """The preset `SENSORS[name]`, with a one-line ValueError naming the choices."""
    if name not in SENSORS:
        raise ValueError(f"unknown sensor {name!r}; choose from {', '.join(SENSORS)}")
    return SENSORS[name]


class SensorReading(NamedTuple):
    """What the sensor reports for depth images of leading shape S (`sense`).

    Attributes:
      depth: S + (H, W) float32 z-depth, metres; 0 where the sensor reports no depth.
      poses: S + (4, 4) float32 optical -> base_link poses the robot reports (the truth times
        the view's pose error).
      shadow: S + (H, W) bool: the second imager's view of the pixel is blocked (stereo shadow).
      band: S + (H, W) bool: the pixel lies outside the second imager's field of view.
      flying: S + (H, W) bool: the pixel took a mixed depth at a discontinuity.
      dropout: S + (H, W) bool: a valid pixel dropped at random.
    """

    depth: jax.Array
    poses: jax.Array
    shadow: jax.Array
    band: jax.Array
    flying: jax.Array
    dropout: jax.Array


def has_depth(depth) -> jax.Array:
    """(..., H, W) bool: the pixel carries a depth (finite and > 0)."""
    return jnp.isfinite(depth) & (depth > 0)


def stereo_shadow(depth, fx: float, offset: float) -> tuple[jax.Array, jax.Array]:
    """Pixels that a second, rectified imager at x = `offset` in the depth frame cannot see.

    The ray from a pixel's surface point P (column u, depth z) to an imager at (offset, 0, 0)
    stays in P's image row, and at column u' it lies at disparity d(u) + |u' - u| (disparity
    d = fx |offset| / z): 1 / z_ray = 1 / z + (u' - u) / (fx offset). So for offset > 0 the
    pixel is hidden when some valid u' > u has d(u') > d(u) + (u' - u), i.e. a surface nearer
    than the ray where the ray crosses column u'. That is u' - d(u') < u - d(u): in the second
    image's columns (u - d) a pixel is hidden when one to its right lands left of it, a
    reverse running minimum along the row (O(W), no loop over pairs). Pixels without depth are
    infinitely far (d = 0) and hide nothing. For offset < 0 the image is mirrored.

    Surfaces are sampled at pixel centres only (and taken as solid behind what the image sees):
    the shadow's edge may fall up to a pixel short, and surfaces turning away from the second
    imager between two samples are missed. Against C MuJoCo rays cast from the right imager
    (tests/sim/test_sim.py, a clutter scene at 424 x 240) it found 86-89 % of the truly hidden pixels
    of the views with most shadow and almost no false ones.

    Args:
      depth: (..., H, W) z-depth, metres (0 or non-finite: no depth).
      fx: horizontal focal length, pixels.
      offset: the second imager's x in the depth camera's optical frame, metres (a D435's right
        imager: +baseline).

    Returns:
      shadow: (..., H, W) bool: pixels with depth whose ray to the imager is blocked.
      band: (..., H, W) bool: pixels with depth outside the imager's view (its column
        u - d < -0.5 for offset > 0: the "left invalid depth band"; u + d > W - 0.5 for offset < 0).
    """
    if offset < 0:
        shadow, band = stereo_shadow(depth[..., ::-1], fx, -offset)
        return shadow[..., ::-1], band[..., ::-1]
    depth = jnp.asarray(depth, jnp.float32)
    valid = has_depth(depth)
    disparity = jnp.where(valid, jnp.float32(fx * offset) / jnp.where(valid, depth, 1.0), 0.0)
    u = jnp.arange(depth.shape[-1], dtype=jnp.float32)
    column = u - disparity  # the pixel's column in the second imager
    right_min = jax.lax.cummin(column, axis=column.ndim - 1, reverse=True)
    nearest_right = jnp.concatenate([right_min[..., 1:], jnp.full_like(right_min[..., :1], jnp.inf)], -1)
    return valid & (nearest_right < column), valid & (column < -0.5)


def _neighbours(depth):
    """(4,) + depth.shape: the up, down, left and right neighbour of each pixel (0 past the edge)."""
    pad = jnp.pad(depth, [(0, 0)] * (depth.ndim - 2) + [(1, 1), (1, 1)])
    return jnp.stack([pad[..., :-2, 1:-1], pad[..., 2:, 1:-1], pad[..., 1:-1, :-2], pad[..., 1:-1, 2:]])


def flying_pixels(depth, key, *, prob: float, jump: float) -> tuple[jax.Array, jax.Array]:
    """Mixed depths at discontinuities: a pixel whose valid 4-neighbour's depth differs from its
    own by more than `jump` takes, with probability `prob`, the depth z + w (z_n - z), w ~ U(0, 1),
    where z_n is the neighbour with the largest difference.

    Args:
      depth: (..., H, W) z-depth, metres (0 or non-finite: no depth; such pixels and neighbours
        are left alone).
      key: PRNG key.
      prob: probability in [0, 1].
      jump: discontinuity threshold, metres.

    Returns:
      (depth with the flying pixels, (..., H, W) bool: the pixels that flew).
    """
    depth = jnp.asarray(depth, jnp.float32)
    valid = has_depth(depth)
    nbrs = _neighbours(jnp.where(valid, depth, 0.0))
    diff = jnp.where(has_depth(nbrs) & valid, jnp.abs(nbrs - depth), 0.0)
    pick = jnp.argmax(diff, axis=0)
    far = jnp.take_along_axis(nbrs, pick[None], axis=0)[0]
    k_which, k_where = jax.random.split(key)
    flies = (jnp.max(diff, axis=0) > jump) & jax.random.bernoulli(k_which, prob, depth.shape)
    w = jax.random.uniform(k_where, depth.shape, jnp.float32)
    return jnp.where(flies, depth + w * (far - depth), depth), flies


def disparity_noise(depth, key, *, fx: float, baseline: float, sigma_px: float) -> jax.Array:
    """Depth plus Gaussian noise sigma_z = z^2 sigma_d / (fx b) on pixels with depth (0 stays 0).

    Args:
      depth: (..., H, W) z-depth, metres.
      key: PRNG key.
      fx: focal length, pixels; baseline: metres; sigma_px: disparity noise sigma_d, pixels.
    """
    depth = jnp.asarray(depth, jnp.float32)
    sigma = depth**2 * jnp.float32(sigma_px / (fx * baseline))
    noisy = depth + sigma * jax.random.normal(key, depth.shape, jnp.float32)
    return jnp.where(has_depth(depth), noisy, depth)


def quantize_disparity(depth, *, fx: float, baseline: float, step_px: float) -> jax.Array:
    """Depth fx b / d_q from the disparity d = fx b / z rounded to whole `step_px` (0 stays 0).

    Args:
      depth: (..., H, W) z-depth, metres; fx: pixels; baseline: metres; step_px: pixels.
    """
    depth = jnp.asarray(depth, jnp.float32)
    valid = has_depth(depth)
    fb = jnp.float32(fx * baseline)
    steps = jnp.round(fb / jnp.where(valid, depth, 1.0) / jnp.float32(step_px))
    quantized = fb / (steps * jnp.float32(step_px))
    return jnp.where(valid & (steps > 0), quantized, jnp.where(valid, 0.0, depth))


def quantize_depth(depth, *, unit: float) -> jax.Array:
    """Depth as a z16 stream delivers it: round(z / unit) whole units (times unit, metres);
    0 counts and counts beyond 65535 are "no depth" (0); non-finite depth becomes 0.

    Args:
      depth: (..., H, W) z-depth, metres; unit: the depth unit, metres (RealSense: 0.001).
    """
    depth = jnp.asarray(depth, jnp.float32)
    counts = jnp.round(jnp.where(has_depth(depth), depth, 0.0) / jnp.float32(unit))
    return jnp.where(counts <= DEPTH_COUNTS_MAX, counts * jnp.float32(unit), 0.0)


def dropout_mask(depth, key, *, prob: float) -> jax.Array:
    """(..., H, W) bool: pixels with depth that drop out, each with probability `prob`."""
    return has_depth(depth) & jax.random.bernoulli(key, prob, jnp.shape(depth))


def _rotation_exp(omega):
    """(..., 3, 3) rotation exp([omega]x) of (..., 3) rotation vectors (Rodrigues' formula, with
    its series where the angle is too small to divide by)."""
    x, y, z = omega[..., 0], omega[..., 1], omega[..., 2]
    zero = jnp.zeros_like(x)
    cross = jnp.stack([jnp.stack([zero, -z, y], -1), jnp.stack([z, zero, -x], -1),
                       jnp.stack([-y, x, zero], -1)], -2)
    theta2 = jnp.sum(omega**2, -1)
    small = theta2 < 1e-8
    theta = jnp.sqrt(jnp.where(small, 1.0, theta2))
    a = jnp.where(small, 1 - theta2 / 6, jnp.sin(theta) / theta)
    b = jnp.where(small, 0.5 - theta2 / 24, (1 - jnp.cos(theta)) / jnp.where(small, 1.0, theta2))
    return jnp.eye(3, dtype=omega.dtype) + a[..., None, None] * cross + b[..., None, None] * (cross @ cross)


def perturb_poses(poses, key, *, sigma: float, sigma_rad: float) -> jax.Array:
    """Reported poses: each true pose times an error [R | t] in its camera frame,
    t ~ N(0, sigma^2 I), R = exp([omega]x) with omega ~ N(0, sigma_rad^2 I).

    Args:
      poses: (..., 4, 4) optical -> base_link; key: PRNG key; sigma: metres; sigma_rad: radians.
    """
    poses = jnp.asarray(poses, jnp.float32)
    k_t, k_r = jax.random.split(key)
    lead = poses.shape[:-2]
    t = sigma * jax.random.normal(k_t, lead + (3,), jnp.float32)
    omega = sigma_rad * jax.random.normal(k_r, lead + (3,), jnp.float32)
    error = jnp.zeros(lead + (4, 4), jnp.float32).at[..., 3, 3].set(1.0)
    error = error.at[..., :3, :3].set(_rotation_exp(omega)).at[..., :3, 3].set(t)
    return poses @ error


def sense(depth, poses, intrinsics: Intrinsics, config: SensorConfig, key) -> SensorReading:
    """Everything the sensor reports for ideal depth rendered from the true poses.

    Args:
      depth: S + (H, W) ideal z-depth, metres (0 or non-finite: no return), S any leading shape.
      poses: S + (4, 4) true optical -> base_link poses.
      intrinsics: the depth camera's (static).
      config: the sensor (static).
      key: PRNG key (the same key gives the same reading).

    Returns:
      SensorReading; with `config.is_ideal` depth and poses are the inputs themselves.
    """
    no = jnp.zeros(jnp.shape(depth), bool)
    if config.is_ideal:
        return SensorReading(depth, poses, no, no, no, no)
    k_noise, k_fly, k_drop, k_pose = jax.random.split(key, _STREAMS)
    ideal = jnp.asarray(depth, jnp.float32)
    shadow = band = flying = dropped = no
    if config.stereo_shadow or config.invalid_band:
        shadow, band = stereo_shadow(ideal, intrinsics.fx, config.baseline)
        shadow, band = shadow & config.stereo_shadow, band & config.invalid_band
    out = jnp.where(has_depth(ideal), ideal, 0.0)
    if config.flying_prob:
        out, flying = flying_pixels(out, k_fly, prob=config.flying_prob, jump=config.flying_jump)
    if config.disparity_noise_px:
        out = disparity_noise(out, k_noise, fx=intrinsics.fx, baseline=config.baseline,
                              sigma_px=config.disparity_noise_px)
    if config.disparity_step_px:
        out = quantize_disparity(out, fx=intrinsics.fx, baseline=config.baseline,
                                 step_px=config.disparity_step_px)
    if config.depth_unit:
        out = quantize_depth(out, unit=config.depth_unit)
    if config.dropout:
        dropped = dropout_mask(out, k_drop, prob=config.dropout)
    out = jnp.where(shadow | band | dropped, 0.0, out)
    if config.pose_sigma or config.pose_sigma_rad:
        poses = perturb_poses(poses, k_pose, sigma=config.pose_sigma, sigma_rad=config.pose_sigma_rad)
    return SensorReading(out, poses, shadow, band, flying & ~(shadow | band | dropped), dropped)


def apply_sensor(depth, poses, intrinsics: Intrinsics, config: SensorConfig, key):
    """(depth, reported poses) of `sense`: what the scan's cloud pipeline receives."""
    reading = sense(depth, poses, intrinsics, config, key)
    return reading.depth, reading.poses


__all__ = [
    "DEPTH_COUNTS_MAX", "SENSORS", "SensorConfig", "SensorName", "SensorReading", "apply_sensor",
    "disparity_noise", "dropout_mask", "flying_pixels", "has_depth", "perturb_poses",
    "quantize_depth", "quantize_disparity", "sense", "sensor_by_name", "stereo_shadow"
]
