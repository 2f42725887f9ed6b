"""`GraspConfig`: what a grasp ranking does (LoCoMo's kernel parameters, the cloud's preparation
and the selection); every grasp type and ranker reads its fields."""

from __future__ import annotations

import dataclasses
import math
from typing import Annotated

import tyro

from jaxzms.kernels import locomo
from jaxzms.kernels.checks import at_least, capacity, positive
from jaxzms.sim.gripper_specs import GRIPPER_BY_NAME, ROBOTIQ_2F85, Gripper


@dataclasses.dataclass(frozen=True)
class GraspConfig(locomo.LocomoParams):
    """What `rank_grasps` does: LoCoMo's kernel parameters (`LocomoParams`, whose fields it
    inherits: lengths in metres, angles in degrees) plus the cloud's preparation and the
    selection. The CLI's `jaxzms grasp` flags are these fields.

    Attributes:
      gripper: the gripper model (CLI: a preset name).
      num_anchors: anchor points drawn per scene (each with its `partners` most antipodal
        partners).
      partners: partner points kept per anchor.
      rotations: approach directions per point pair, spread over +-max_tilt_deg.
      friction: friction coefficient of the antipodal test (cone half angle atan(mu));
        `--friction-cone` on the command line.
      max_tilt_deg: largest approach angle from straight down, degrees.
      contact_depth: an object point is under a pad within this distance in front of it, metres.
      clearance: free space the fingers, palm and bench keep from the cloud, metres.
      min_contacts: fewest object points under each pad.
      open_margin: pre-grasp opening beyond the contact on each side, metres.
      bench_z: bench top height in the cloud's frame, metres.
      weights: (w_1, w_2) of eq. 2.9, >= 0, summing to 1.
      centroid_sigma: prefer grasps near the cloud's centroid with this length scale, metres
        (the thesis's proposal for single homogeneous objects); None: off.
      radius: rho of the ZMS compared by LoCoMo, metres (the LoCoMo authors used 4 x voxel).
      voxel_size: voxel grid applied to the cloud first, metres (None or 0: the cloud as given).
      normal_radius: PCA ball radius for normals, metres (None: rho, so one walk of the cell
        grid gives both the ZMS and the normals). 10 mm: at rho = 16 mm the ball of a point on
        a small part's side spans the neighbouring faces, its normal tilts out of the friction
        cone and the antipodal pairing fails (on the tune split of scenes/unseen, 44 settled
        parts: a feasible grasp on 37 with rho-sized balls, 42 at 8 mm, 43 at 10 mm).
      sigma: standard deviation of the isotropic Gaussian of eq. 2.5, metres (None: Sigma =
        (rho/100) I as in the LoCoMo authors' code, i.e. sigma = sqrt(rho / 100)).
      seed: anchor sampling seed.
      top_k: grasps returned.
      min_separation: drop a grasp whose centre lies closer than this to a better one with
        nearly the same closing axis and approach (`SAME_ANGLE_DEG`), metres; 0 keeps the exact
        ranking.
      bench_y: the bench's side edges (y) in the cloud's frame, metres (jaxzms's bench in
        base_link): where the `edge` type grasps what overhangs and `grasping.push` pushes to.
    """

    gripper: Annotated[Gripper, GRIPPER_BY_NAME] = ROBOTIQ_2F85
    num_anchors: Annotated[int, tyro.conf.arg(aliases=("--anchors",))] = 256
    # The friction cone's mu is --friction-cone on the command line (pads' friction is --pad-friction).
    friction: Annotated[float, tyro.conf.arg(name="friction_cone")] = 0.3
    # Chosen by the host per run, not by users:
    contact_capacity: Annotated[int, tyro.conf.Suppress] = 256
    collisions: Annotated[bool, tyro.conf.Suppress] = True
    chunk: Annotated[int, tyro.conf.Suppress] = 16
    radius: float = 0.016
    voxel_size: float | None = 0.004
    normal_radius: float | None = 0.010
    sigma: float | None = None
    seed: int = 0
    top_k: int = 10
    min_separation: float = 0.01
    bench_y: tuple[float, float] = (-0.5, 0.5)

    def __post_init__(self):
        for f in ("radius", "contact_depth"):
            positive(f, getattr(self, f))
        at_least("friction", self.friction, strict=True)
        at_least("max_tilt_deg", self.max_tilt_deg, strict=True)
        for f in ("normal_radius", "sigma", "centroid_sigma"):
            if getattr(self, f) is not None:
                positive(f"{f} (or None)", getattr(self, f))
        if self.voxel_size is not None:
            at_least("voxel_size (0 or None: none)", self.voxel_size)
        for f in ("num_anchors", "partners", "rotations", "top_k"):
            capacity(f, getattr(self, f))
        at_least("min_separation", self.min_separation)
        try:
            low, high = (float(v) for v in self.bench_y)
        except (TypeError, ValueError):
            raise ValueError(f"bench_y must be two numbers (low, high), got {self.bench_y!r}") from None
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ValueError(f"bench_y must be (low, high) with low < high, got {self.bench_y!r}")
        object.__setattr__(self, "bench_y", (low, high))  # hashable: the kernels' static argument
        if len(self.weights) != 2 or min(self.weights) < 0 or abs(sum(self.weights) - 1) > 1e-6:
            raise ValueError(f"weights must be two numbers >= 0 summing to 1, got {self.weights!r}")

    @property
    def leaf(self) -> float | None:
        """The voxel leaf applied first, or None."""
        return self.voxel_size or None

    @property
    def normal_ball(self) -> float:
        return self.normal_radius if self.normal_radius is not None else self.radius

    @property
    def sigma_m(self) -> float:
        return self.sigma if self.sigma is not None else math.sqrt(self.radius / 100)

    def params(self, contact_capacity: int, collisions: bool = True) -> locomo.LocomoParams:
        """The kernels' static parameters at a contact capacity."""
        return dataclasses.replace(self.kernel_params(), contact_capacity=contact_capacity,
                                   collisions=collisions)


HOST_CHOSEN = ("gripper", "contact_capacity", "collisions", "chunk")
"""GraspConfig fields not written as its `config` (the gripper has its own entry; the rest are
chosen per run)."""


def selection(config: GraspConfig, top_k, min_separation) -> tuple[int, float]:
    """(top_k, min_separation): the arguments where given, else the config's; checked."""
    top_k = config.top_k if top_k is None else capacity("top_k", top_k)
    min_separation = config.min_separation if min_separation is None else min_separation
    at_least("min_separation", min_separation)
    return top_k, float(min_separation)


__all__ = [
    "GraspConfig", "HOST_CHOSEN", "selection"
]
