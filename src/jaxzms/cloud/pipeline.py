"""The thesis's cloud construction (3.4, Appendix D-G) and ZMS as one batched JAX function.

    depth (V, H, W) -> deproject -> optical -> base_link (eq 2.1, 2.2)
      -> pass-through z in [0.002, 1.0] -> voxel grid 0.5 mm, per view
      -> assemble the V views -> pass-through x in [0.09, 1.5] -> voxel grid (leaf)
      -> ZMS at rho

`views_to_cloud` is pure and jits/vmaps over worlds (a leading axis on depth and poses) and over
the traced leaf and rho; capacities are static arguments chosen on the host (`run_scan`),
and every stage reports overflow instead of truncating silently.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from typing import Annotated, Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import tyro

from jaxzms.cloud.capacity import Capacities, RunOutcome, run_growing
from jaxzms.common.compile import compiled_once, next_pow2
from jaxzms.kernels.bench import DEFAULT_BANDS, align_to_bench
from jaxzms.kernels.camera import Intrinsics, deproject_depth, transform_points
from jaxzms.kernels.checks import at_least, float32_kernel, positive
from jaxzms.kernels.overflow import Overflow, flag, reduce_flags
from jaxzms.kernels.tsdf import Weighting, extract_surface, grid_over_box, integrate
from jaxzms.kernels.view_align import register_views
from jaxzms.kernels.voxel import crop_box, voxel_down_sample
from jaxzms.kernels.zms import ZeroMomentShift, zero_moment_shift

_INF = float("inf")


OUTSIDE_SIGMAS = 4.0
"""The views' points past the TSDF's box within this many standard deviations of their height's
noise above the z crop's floor are taken for the bench (`TsdfConfig.outside`): 4 sigma leaves ~3e-5
of a Gaussian bench, ~1 point in 30,000."""

WORKSPACE_BOX = ((0.30, -0.25, -0.01), (0.80, 0.25, 0.16))
"""The fused box of a clutter scene (base_link lower, upper corners, metres): 50 cm square about
the piles' and packed scenes' centre (x 0.55 m, `sim.layouts`), VGN's 30 cm workspace cube with
room for the parts a scene spreads (settled benchmark scenes of 5 tune parts, seeds 0-3, reach
x 0.34-0.73, y -0.21-0.19, 13 cm high; packed scenes of the larger parts reach further, and
past the box the views' own points are kept, `TsdfConfig.outside`); 17 cm high. At the default
1.5 mm voxel, 336 x 336 x 120 voxels (each axis rounded up to 8), 5x the object place's grid."""


@dataclasses.dataclass(frozen=True)
class TsdfConfig:
    """The TSDF fusion of `CloudConfig.fusion = "tsdf"` (`kernels.tsdf`): a dense grid over a
    fixed box of the workspace (base_link), as VGN's 30 cm cube; the box, not the views, fixes
    the shapes, so every scan of one config shares one compiled program.

    Attributes:
      voxel: voxel edge, metres.
      trunc: truncation distance, metres: larger than the depth noise and the views' pose
        disagreement (a D435's ~1.5 mm / 0.3 deg moves a view's surface 3-6 mm), smaller than
        the thinnest part (a wider band also rounds convex corners outward).
      box_lower, box_upper: the fused box's corners, base_link, metres (the bench region
        around the thesis's object place, x ~ 0.4 m; z from just under the bench top).
      weighting: each measurement's weight: 1, or 1 / depth^2 (`kernels.tsdf.Weighting`).
      min_weight: a voxel needs more accumulated weight than this to carry the surface
        (constant weights: 1.5 = two views saw it; erases one view's flying pixels).
      max_points: capacity of the fused surface's points (overflow is reported).
      bench_align: before fusing, correct each view's pose by the bench it saw (the bench top
        is z = 0 in base_link: `kernels.bench.align_to_bench`): its tilt and height, not its
        x, y or yaw (a plane cannot show those). Off: the reported poses as they are.
      bench_bands: the bench fit's narrowing bands, metres (`kernels.bench.DEFAULT_BANDS`).
      outside: what becomes of the views' points outside the grid's x, y (the box rounded up to
        whole blocks of voxels, `grid()`): "drop" (the default:
        the box holds the scene) or "views" (kept as each view saw them, unfused, beside the
        fused surface: a scene reaching past the box loses nothing, `sim.scan.fusion_for`).
        Those raw points are the noisy depth itself: one lower than `CloudConfig.z_crop`'s
        floor plus `OUTSIDE_SIGMAS` times its height's noise (sigma_z = z^2 sigma_d / (f b) at
        its depth z, sigma_d = `outside_noise_px`, b = `CloudConfig.baseline`, times the vertical
        part of its ray: a grazing view's depth error moves a point mostly sideways), or
        farther than `outside_margin` past the grid in x or y, is dropped: a D435's bench 1.2 m
        away reads 5 mm rms in depth, and those sparse points would read as parts and stretch
        the scene over the whole bench.
      outside_noise_px: the views' disparity noise sigma_d for that cut, pixels (D435: 0.08;
        `sim.scan.fusion_for` sets the scan's sensor's).
      outside_margin: how far past the grid the views' points are kept, metres (0.4: past the
        clutter box's y = +-0.25 m, the bench's side edges at +-0.5 m and a 15 cm overhang).
      align_rounds: after the bench, register the views to each other in x, y and yaw
        (`kernels.view_align.register_views`: each view's points above the bench aligned to
        every other view's surface, the pairs solved together as a pose graph, the views' mean
        frame kept) in this many rounds (0: off, the default: on 12 small tuning parts it
        left rank-1 success unchanged, experiment 18).
    """

    voxel: Annotated[float, tyro.conf.arg(name="tsdf-voxel")] = 0.0015
    trunc: Annotated[float, tyro.conf.arg(name="tsdf-trunc")] = 0.006
    box_lower: Annotated[tuple[float, float, float], tyro.conf.arg(name="tsdf-box-lower")] = (
        0.28, -0.12, -0.01)
    box_upper: Annotated[tuple[float, float, float], tyro.conf.arg(name="tsdf-box-upper")] = (
        0.52, 0.12, 0.14)
    weighting: Annotated[Weighting, tyro.conf.arg(name="tsdf-weighting")] = "constant"
    min_weight: Annotated[float, tyro.conf.arg(name="tsdf-min-weight")] = 0.0
    max_points: Annotated[int, tyro.conf.arg(name="tsdf-max-points")] = 1 << 18
    bench_align: Annotated[bool, tyro.conf.arg(name="tsdf-bench-align")] = True
    bench_bands: Annotated[tuple[float, ...], tyro.conf.arg(name="tsdf-bench-bands")] = DEFAULT_BANDS
    align_rounds: Annotated[int, tyro.conf.arg(name="tsdf-align-rounds")] = 0
    outside: Annotated[Literal["drop", "views"], tyro.conf.arg(name="tsdf-outside")] = "drop"
    outside_noise_px: Annotated[float, tyro.conf.arg(name="tsdf-outside-noise-px")] = 0.08
    outside_margin: Annotated[float, tyro.conf.arg(name="tsdf-outside-margin")] = 0.40

    def __post_init__(self):
        positive("tsdf voxel", self.voxel)
        positive("tsdf trunc", self.trunc)
        at_least("tsdf min_weight", self.min_weight)
        positive("tsdf max_points", self.max_points)
        at_least("tsdf align_rounds", self.align_rounds)
        at_least("tsdf outside_noise_px", self.outside_noise_px)
        at_least("tsdf outside_margin", self.outside_margin)
        if self.outside not in ("drop", "views"):
            raise ValueError(f"tsdf outside must be 'drop' or 'views', got {self.outside!r}")
        if not self.bench_bands or any(not b > 0 for b in self.bench_bands):
            raise ValueError(f"tsdf bench_bands must be positive half-widths, got {self.bench_bands!r}")

    def over_workspace(self) -> TsdfConfig:
        """This config with its box over the clutter workspace (`WORKSPACE_BOX`) and its surface
        capacity grown with the box's area, where it has the default object-place box; a box the
        user set is kept."""
        default = TsdfConfig()
        if (self.box_lower, self.box_upper) != (default.box_lower, default.box_upper):
            return self
        wide = dataclasses.replace(self, box_lower=WORKSPACE_BOX[0], box_upper=WORKSPACE_BOX[1])
        # the surface's capacity grows with the box's area: 8 crossings per column of voxels
        # (the bench's one in each, the parts' walls and tops), a power of two
        need = max(self.max_points, 8 * int(np.prod(wide.grid().shape[:2])))
        return dataclasses.replace(wide, max_points=1 << int(np.ceil(np.log2(need))))

    def grid(self):
        """The `kernels.occupancy.Grid` over the box."""
        return grid_over_box(self.box_lower, self.box_upper, self.voxel)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class CloudConfig:
    """Static settings of the cloud construction (hashable: a static jit argument).

    On the command line the fields are flags of their own name (`--view-voxel`), except
    `depth_min` (`--near`) and `depth_max` (`--far`), and the TSDF's (`--tsdf-voxel`, ...); the
    intrinsics come from the command.

    Attributes:
      intrinsics: depth camera intrinsics.
      depth_min: near cut-off, metres (D435: 0.2; the thesis's Gazebo plugin cut at 0.5).
      depth_max: far cut-off, metres.
      view_voxel: voxel leaf applied to each view, metres (thesis: 0.5 mm).
      z_crop: pass-through on z per view, base_link, metres (drops the bench top).
      x_crop: pass-through on x after assembly, base_link, metres (drops the robot base).
      noise_px: stereo disparity noise sigma_d in pixels (0: none); sigma_z = z^2 sigma_d / (f b).
        Kept for earlier scans and sweeps (same draws as before); a simulated scan's full D435
        model (shadows, quantisation, flying pixels, pose error) is `jaxzms.sim.sensor`, applied
        to the depth before this pipeline; the scan refuses both noises at once.
      baseline: stereo baseline, metres (D435: 50 mm).
      fusion: what a noisy sensor's views go through before the crops and voxel grids:
        "none" (each view deprojected, the thesis's construction), "tsdf" (the views fused
        into a truncated signed distance volume, `tsdf`, and its zero crossing taken as the
        one cloud; the per-view counts then hold the fused surface in view 1's column), or
        "auto" (the default: "tsdf" where the depth is known to be noisy, `noise_px` > 0 or a
        simulated sensor other than the ideal one (`sim.scan` resolves that), else "none": an
        ideal scan and a real capture keep the thesis's construction unless asked).
      tsdf: the TSDF fusion's settings (used with fusion "tsdf").
    """

    intrinsics: Annotated[Intrinsics, tyro.conf.Suppress] = Intrinsics.d435(640, 480)
    depth_min: Annotated[float, tyro.conf.arg(name="near")] = 0.2
    depth_max: Annotated[float, tyro.conf.arg(name="far")] = 10.0
    view_voxel: float = 0.0005
    z_crop: tuple[float, float] = (0.002, 1.0)
    x_crop: tuple[float, float] = (0.09, 1.5)
    noise_px: float = 0.0
    baseline: float = 0.05
    fusion: Literal["auto", "none", "tsdf"] = "auto"
    tsdf: TsdfConfig = TsdfConfig()

    def __post_init__(self):
        at_least("depth_min (near cut-off)", self.depth_min)
        at_least("depth_max", self.depth_max, self.depth_min, strict=True)
        positive("view_voxel", self.view_voxel)
        at_least("noise_px", self.noise_px)
        positive("baseline", self.baseline)
        if self.fusion not in ("auto", "none", "tsdf"):
            raise ValueError(f"fusion must be 'auto', 'none' or 'tsdf', got {self.fusion!r}")

    @property
    def fuses(self) -> bool:
        """Whether the views are fused: "tsdf", or "auto" with `noise_px` > 0."""
        return self.fusion == "tsdf" or (self.fusion == "auto" and self.noise_px > 0)

    def with_noisy_depth(self, noisy: bool) -> CloudConfig:
        """This config with "auto" decided: "tsdf" where `noisy` (a non-ideal sensor's depth)."""
        return dataclasses.replace(self, fusion="tsdf") if noisy and self.fusion == "auto" else self

    def fusion_json(self) -> dict:
        """summary.json's record of the fusion: what was asked, what ran and, fused, its settings."""
        kind = "tsdf" if self.fuses else "none"
        return {"kind": kind, "asked": self.fusion, **(self.tsdf.to_json() if self.fuses else {})}


@dataclasses.dataclass(frozen=True)
class ZmsConfig:
    """The final voxel leaf and the ZMS radius of a scan (traced: a sweep vmaps over them).

    Attributes:
      voxel_size: voxel leaf after assembly, metres (the thesis: 0.5-7 mm).
      radius: ZMS ball radius rho, metres.
    """

    voxel_size: float = 0.001
    radius: float = 0.008

    def __post_init__(self):
        positive("voxel_size", self.voxel_size)
        positive("radius", self.radius)


class ScanCloud(NamedTuple):
    """Result of `views_to_cloud` for one world (leading world axes when vmapped).

    Attributes:
      points: (P, 3) float32, base_link, metres: the assembled, voxelised cloud; zeros past count.
      valid: (P,) bool.
      count: () int32 points in the cloud (may exceed P: see overflow).
      zms: ZeroMomentShift of the cloud (rows past count are zero).
      view_counts: (4, V) int32 points per view after: deprojection, z crop, view voxel grid, and
        (row 3) the x crop of the assembled cloud.
      stage_counts: (3,) int32: assembled points, after the x crop, after the final voxel grid.
      flags: () int32 `Overflow` code of every stage: VOXELS_FULL (the cloud did not fit in P
        points), INDEX_RANGE (a voxel index beyond int32), VIEW_VOXELS_FULL, and the ZMS's
        CELL_CUT / BALL_OVER.
    """

    points: jax.Array
    valid: jax.Array
    count: jax.Array
    zms: ZeroMomentShift
    view_counts: jax.Array
    stage_counts: jax.Array
    flags: jax.Array


def stereo_noise(key, depth: jax.Array, config: CloudConfig) -> jax.Array:
    """Add seeded D435-like depth noise: sigma_z = z^2 * sigma_d / (f * b)."""
    sigma = depth**2 * config.noise_px / (config.intrinsics.fx * config.baseline)
    return depth + sigma * jax.random.normal(key, depth.shape, depth.dtype)


@float32_kernel
def views_to_cloud(depth, poses, voxel_size, radius, key=None, *, config: CloudConfig, max_points: int,
               cell_capacity: int) -> ScanCloud:
    """Views of one world -> assembled, voxelised cloud in base_link, and its ZMS.

    Args:
      depth: (V, H, W) z-depth, metres (0 or NaN: no return).
      poses: (V, 4, 4) camera_depth_optical_frame -> base_link.
      voxel_size: final voxel leaf, metres (traced: vmap it for sweeps).
      radius: ZMS rho, metres (traced).
      config: static settings.
      max_points: static capacity of the final cloud.
      cell_capacity: static ZMS capacity.
      key: PRNG key for depth noise (needed when config.noise_px > 0).
    """
    depth = jnp.asarray(depth, jnp.float32)
    if config.noise_px > 0:
        if key is None:
            raise ValueError("config.noise_px > 0 needs a PRNG key")
        depth = stereo_noise(key, depth, config)
    if config.fuses:
        return fused_cloud(depth, poses, voxel_size, radius, config=config, max_points=max_points,
                           cell_capacity=cell_capacity)
    pts, valid = deproject_depth(depth, config.intrinsics, depth_min=config.depth_min,
                                 depth_max=config.depth_max)
    pts = transform_points(pts, poses)
    return assemble_views(
        pts, valid, voxel_size, radius, config=config, max_points=max_points, cell_capacity=cell_capacity
    )


@float32_kernel
def fused_cloud(depth, poses, voxel_size, radius, *, config: CloudConfig, max_points: int,
                cell_capacity: int) -> ScanCloud:
    """`views_to_cloud` with fusion "tsdf": the views fused (`kernels.tsdf.integrate` over
    `config.tsdf`'s box; with `bench_align` each view's pose first registered to the bench,
    `kernels.bench`, then with `align_rounds` to the other views in x, y and yaw,
    `kernels.view_align`), the zero crossing taken as one view's points, then the crops, voxel
    grids and ZMS of `assemble_views`. Row 0 of `view_counts` holds each view's depth returns,
    rows 1-3 the fused surface's counts in view 1's column (zeros in the others; with `outside`
    "views", the views' points past the box counted in with it); the surface's overflow sets
    SURFACE_FULL (its capacity is `TsdfConfig.max_points`)."""
    t = config.tsdf
    grid = t.grid()
    if t.bench_align:
        poses, _ = align_to_bench(depth, poses, config.intrinsics, depth_min=config.depth_min,
                                  depth_max=config.depth_max, bands=t.bench_bands)
    if t.align_rounds:
        poses, _ = register_views(depth, poses, config.intrinsics, grid, trunc=t.trunc, rounds=t.align_rounds,
                                  depth_min=config.depth_min, depth_max=config.depth_max)
    volume = integrate(depth, poses, config.intrinsics, grid, trunc=t.trunc, depth_min=config.depth_min,
                       depth_max=config.depth_max, weighting=t.weighting)
    surface = extract_surface(volume, grid, max_points=t.max_points, min_weight=t.min_weight,
                              max_jump=t.trunc)
    seen, returns = deproject_depth(depth, config.intrinsics, depth_min=config.depth_min,
                                    depth_max=config.depth_max)
    points, valid = surface.points[None], surface.valid[None]
    if t.outside == "views":  # the views' own points past the box's x, y, beside the surface
        # a z-depth error e moves a point by e (x/z, y/z, 1) (optical frame): its height in
        # base_link by e times that ray's vertical part; the far bench, seen at a grazing angle,
        # moves a fraction of sigma_z up or down
        per_z2 = np.float32(t.outside_noise_px / (config.intrinsics.fx * config.baseline))
        depth_z = seen[..., 2]
        seen = transform_points(seen, poses)
        rise = jnp.abs(seen[..., 2] - jnp.asarray(poses, jnp.float32)[:, None, 2, 3])  # (R p)_z
        sigma_up = per_z2 * depth_z * rise  # = sigma_z |vertical part of (x/z, y/z, 1)|
        xy = seen[..., :2]
        lo = np.asarray(grid.origin[:2], np.float32)  # the grid's extent (its box rounded up)
        hi = lo + np.asarray(grid.shape[:2], np.float32) * np.float32(grid.voxel)
        inside = jnp.all((xy >= lo) & (xy <= hi), -1)
        near = jnp.all((xy >= lo - t.outside_margin) & (xy <= hi + t.outside_margin), -1)
        above = seen[..., 2] > config.z_crop[0] + OUTSIDE_SIGMAS * sigma_up  # not the noisy bench
        width = max(points.shape[1], seen.shape[1])
        pad = lambda a, fill: jnp.pad(a, [(0, 0), (0, width - a.shape[1])] + [(0, 0)] * (a.ndim - 2),  # noqa: E731
                                      constant_values=fill)
        points = jnp.concatenate([pad(points, 0.0), pad(seen, 0.0)])
        valid = jnp.concatenate([pad(valid, False), pad(returns & ~inside & near & above, False)])
    out = assemble_views(points, valid, voxel_size, radius, config=config, max_points=max_points,
                         cell_capacity=cell_capacity)
    counts = jnp.zeros((4, depth.shape[0]), jnp.int32).at[0].set(returns.sum(-1).astype(jnp.int32))
    counts = counts.at[1:, 0].set(out.view_counts[1:].sum(-1))
    full = jnp.where(surface.flags & int(Overflow.VOXELS_FULL), jnp.int32(int(Overflow.SURFACE_FULL)), 0)
    return out._replace(view_counts=counts, flags=out.flags | full)


@float32_kernel
def assemble_views(
    points, valid, voxel_size, radius, key=None, *, config: CloudConfig, max_points: int, cell_capacity: int
) -> ScanCloud:
    """Views already in base_link -> the same stages as `views_to_cloud` after the transform.

    Args:
      points: (V, P, 3) base_link, metres (a view's points; padded rows masked).
      valid: (V, P) bool.
      voxel_size, radius, config, max_points, cell_capacity: as `views_to_cloud` (`key` unused: no
        depth to add noise to).
    """
    pts = jnp.asarray(points, jnp.float32)
    lower_z = jnp.array([-_INF, -_INF, config.z_crop[0]])
    upper_z = jnp.array([_INF, _INF, config.z_crop[1]])
    cropped = crop_box(pts, valid, lower_z, upper_z)
    views = jax.vmap(lambda p, v: voxel_down_sample(p, config.view_voxel, valid=v))(pts, cropped)
    n_views, per_view = views.points.shape[:2]
    assembled = views.points.reshape(n_views * per_view, 3)
    assembled_valid = views.valid.reshape(-1)
    lower_x = jnp.array([config.x_crop[0], -_INF, -_INF])
    upper_x = jnp.array([config.x_crop[1], _INF, _INF])
    kept = crop_box(assembled, assembled_valid, lower_x, upper_x)
    cloud = voxel_down_sample(assembled, voxel_size, valid=kept, max_voxels=max_points)
    zms = zero_moment_shift(cloud.points, radius, valid=cloud.valid, cell_capacity=cell_capacity)
    view_counts = jnp.stack(
        [
            valid.sum(-1),
            cropped.sum(-1),
            views.count,
            kept.reshape(n_views, per_view).sum(-1),
        ]
    ).astype(jnp.int32)
    stage_counts = jnp.stack([assembled_valid.sum(), kept.sum(), cloud.count]).astype(jnp.int32)
    view_flags = reduce_flags(views.flags)
    flags = (
        cloud.flags
        | reduce_flags(zms.flags)
        | (view_flags & int(Overflow.INDEX_RANGE))
        | flag(view_flags & int(Overflow.VOXELS_FULL), Overflow.VIEW_VOXELS_FULL)
    )
    return ScanCloud(cloud.points, cloud.valid, cloud.count, zms, view_counts, stage_counts, flags)


@functools.cache
def _batched(config: CloudConfig, max_points: int, cell_capacity: int, stage=views_to_cloud):
    fn = functools.partial(stage, config=config, max_points=max_points, cell_capacity=cell_capacity)
    return jax.jit(jax.vmap(fn, in_axes=(0, 0, None, None, 0)))


_COMPILED: dict = {}


def compiled_pipeline(config, max_points, cell_capacity, args, stage=views_to_cloud):
    """(AOT-compiled batched `stage` for these capacities and the shapes of `args`, compile
    seconds: 0 when it was compiled before)."""
    key = (config, max_points, cell_capacity, stage) + tuple(
        (a.shape, str(a.dtype)) for a in jax.tree.leaves(args)
    )
    return compiled_once(_COMPILED, key, _batched(config, max_points, cell_capacity, stage), *args)


def default_cell_capacity(voxel_size: float, radius: float) -> int:
    """A first ZMS capacity for a voxelised surface: about 2.5 pi (rho / leaf)^2 points."""
    return next_pow2(max(16, int(2.5 * np.pi * (radius / voxel_size) ** 2)))


def run_scan_clouds(depth, poses, voxel_size: float, radius: float, config: CloudConfig, *,
                    max_points: int = 1 << 15, cell_capacity: int | None = None, seed: int = 0,
                    max_attempts: int = 6, to_host: bool = True):
    """Host driver: batched `views_to_cloud` over worlds, growing capacities until nothing overflows.

    Args:
      depth: (B, V, H, W) metres; poses: (B, V, 4, 4).
      voxel_size, radius: final leaf and rho, metres.
      config: static settings.
      max_points, cell_capacity: first capacities (grown on overflow: each growth recompiles).
      seed: seed of the depth noise.
      to_host: return the ScanCloud as NumPy (else it stays on the device).

    Returns:
      (ScanCloud as NumPy (or device arrays) with a leading world axis, RunInfo: capacities,
       attempts, compile and run seconds).
    """
    args = (np.asarray(depth, np.float32), np.asarray(poses, np.float32), np.float32(voxel_size),
            np.float32(radius), jax.random.split(jax.random.PRNGKey(seed), np.shape(depth)[0]))
    return _run(views_to_cloud, args, voxel_size, radius, config, max_points, cell_capacity, max_attempts,
                to_host)


def compile_scan_clouds(config: CloudConfig, max_points: int, cell_capacity: int, worlds: int, views: int):
    """Compile, ahead of any data, the batched pipeline that `run_scan_clouds` will run on
    `worlds` x `views` depth images of `config`'s resolution with these capacities; returns
    the compile seconds (0 if it was compiled already). Thread-safe to call beside rendering."""
    k = config.intrinsics
    f32 = np.float32
    args = (jax.ShapeDtypeStruct((worlds, views, k.height, k.width), f32),
            jax.ShapeDtypeStruct((worlds, views, 4, 4), f32),
            jax.ShapeDtypeStruct((), f32), jax.ShapeDtypeStruct((), f32),
            jax.eval_shape(lambda: jax.random.split(jax.random.PRNGKey(0), worlds)))
    return compiled_pipeline(config, max_points, cell_capacity, args, views_to_cloud)[1]


def run_point_views(points, valid, voxel_size: float, radius: float, config: CloudConfig, *,
                    max_points: int = 1 << 15, cell_capacity: int | None = None, max_attempts: int = 6):
    """Host driver of `assemble_views` over worlds: (B, V, P, 3) base_link points and (B, V, P)
    masks in, the same (ScanCloud, RunInfo) as `run_scan_clouds` out."""
    args = (np.asarray(points, np.float32), np.asarray(valid, bool), np.float32(voxel_size),
            np.float32(radius), jax.random.split(jax.random.PRNGKey(0), np.shape(points)[0]))
    return _run(assemble_views, args, voxel_size, radius, config, max_points, cell_capacity, max_attempts)


def _run(stage, args, voxel_size, radius, config, max_points, cell_capacity, max_attempts, to_host=True):
    positive("voxel_size", voxel_size)  # inside the jitted stages they are traced: unchecked
    positive("radius", radius)
    if np.shape(args[0])[0] < 1:
        raise ValueError("no worlds to scan (the batch axis is empty)")
    first = Capacities(
        max_points=max_points,
        # No cell holds more than the cloud: a leaf far below rho must not ask for 2^69 slots.
        cell_capacity=min(default_cell_capacity(voxel_size, radius), next_pow2(max_points))
        if cell_capacity is None else cell_capacity,
    )

    def attempt(caps: Capacities) -> RunOutcome:
        fn, compile_s = compiled_pipeline(config, caps.max_points, caps.cell_capacity, args, stage)
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        # Only what decides a retry comes to the host here.
        flags, count = jax.device_get((reduce_flags(out.flags), jnp.max(out.count)))
        return RunOutcome(out, int(flags), {"max_points": int(count)}, compile_s, time.perf_counter() - t0)

    out, info = run_growing(attempt, first, max_attempts=max_attempts, what="scan pipeline")
    if to_host:
        t0 = time.perf_counter()
        out = jax.device_get(out)
        info = dataclasses.replace(info, run_s=info.run_s + time.perf_counter() - t0)
    return out, info


__all__ = [
    "CloudConfig", "OUTSIDE_SIGMAS", "ScanCloud", "TsdfConfig", "WORKSPACE_BOX", "ZmsConfig",
    "assemble_views",
    "compile_scan_clouds", "compiled_pipeline", "default_cell_capacity", "fused_cloud", "run_point_views",
    "run_scan_clouds", "stereo_noise", "views_to_cloud"
]
