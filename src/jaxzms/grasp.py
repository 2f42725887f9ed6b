"""LoCoMo grasp ranking on the host: a cloud in, ranked parallel-jaw grasps out.

    cloud -> [voxel grid] -> ZMS at rho and PCA normals (kernels) -> antipodal pairs x rotations
          -> LoCoMo contact scores, collision and bench tests (kernels.locomo) -> top-k grasps

`rank_grasps` handles one cloud; `rank_grasps_batch` pads several clouds to one shape and ranks
them in one vmapped call (the GPU path). Capacities (ball sizes, contact neighbourhoods) are
chosen and grown here, outside jit, so no result is silently truncated.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from typing import Annotated

import jax
import numpy as np
import tyro

from jaxzms import host
from jaxzms.capacity import Attempt, Capacities, cell_capacity_for, run_growing
from jaxzms.gripper import GRIPPER_BY_NAME, ROBOTIQ_2F85, Gripper, pad_zms
from jaxzms.kernels import locomo, occupancy
from jaxzms.kernels.checks import at_least, capacity, positive
from jaxzms.kernels.normals import ball_features, estimate_normals
from jaxzms.kernels.overflow import reduce_flags
from jaxzms.kernels.zms import zero_moment_shift
from jaxzms.transforms import matrix_to_quat_xyzw, quat_xyzw_to_matrix
from jaxzms.util import next_pow2, warn_implausible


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
      friction: friction coefficient of the antipodal test (cone half angle atan(mu)).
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
    """

    gripper: Annotated[Gripper, GRIPPER_BY_NAME] = ROBOTIQ_2F85
    num_anchors: Annotated[int, tyro.conf.arg(aliases=("--anchors",))] = 256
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


@dataclasses.dataclass(frozen=True)
class GraspSet:
    """Ranked grasps of one cloud, best first, in the cloud's frame (NumPy).

    Attributes:
      position: (K, 3) grasp centre, between the pad centres.
      rotation: (K, 3, 3) columns: closing axis, y, approach.
      width: (K,) pad-to-pad distance at contact.
      score: (K,) LoCoMo rank R.
      contact: (K, 2) C_1, C_2; contacts: (K, 2) points under each pad.
      candidates: candidates scored; feasible: candidates that passed every test.
      rejected: counts by reason (no pair, tilt, bench, collision, few contacts).
      cloud: (N, 3) the cloud that was ranked (after the voxel grid).
      timings: seconds (prepare, rank, compile apart where measured).
      tip_shift: (K,) how far each grasp is drawn back from its contacts along the approach,
        m: > 0 for a fingertip grasp (`LocomoParams.fingertip`); None: all 0.
    """

    position: np.ndarray
    rotation: np.ndarray
    width: np.ndarray
    score: np.ndarray
    contact: np.ndarray
    contacts: np.ndarray
    candidates: int
    feasible: int
    rejected: dict
    cloud: np.ndarray
    timings: dict
    tip_shift: np.ndarray | None = None

    @property
    def quaternion_xyzw(self) -> np.ndarray:
        """(K, 4) rotations as unit quaternions (x, y, z, w), the ROS order."""
        return np.array([matrix_to_quat_xyzw(r) for r in self.rotation]).reshape(-1, 4)

    def to_json(self, config: GraspConfig) -> dict:
        rows = []
        for i in range(len(self.score)):
            rot = self.rotation[i]
            rows.append({
                "rank": i + 1, "score": float(self.score[i]),
                "position": self.position[i].tolist(),
                "quaternion_xyzw": self.quaternion_xyzw[i].tolist(),
                "closing_axis": rot[:, 0].tolist(), "approach": rot[:, 2].tolist(),
                "width": float(self.width[i]), "contact_scores": self.contact[i].tolist(),
                "contact_points": self.contacts[i].tolist(),
                "tip_shift": float(self.tip_shift[i]) if self.tip_shift is not None else 0.0,
            })
        g = dataclasses.asdict(config.gripper)
        cfg = {k: v for k, v in dataclasses.asdict(config).items() if k not in HOST_CHOSEN}
        return {"frame": "base_link", "gripper": g, "config": cfg, "sigma_m": config.sigma_m,
                "normal_radius_m": config.normal_ball, "points": int(len(self.cloud)),
                "candidates": self.candidates, "feasible": self.feasible,
                "rejected": self.rejected, "timings_s": self.timings, "grasps": rows}


HOST_CHOSEN = ("gripper", "contact_capacity", "collisions", "chunk")
"""GraspConfig fields not written as its `config` (the gripper has its own entry; the rest are
chosen per run)."""

REASONS = ("no_pair", "tilt", "bench", "collision", "few_contacts", "unknown_space")
SAME_ANGLE_DEG = 20.0
"""Two grasps closer than min_separation are one grasp when their closing axes and their
approaches are also within this angle."""


@functools.cache
def _jitted_rank(params: locomo.LocomoParams, batched: bool):
    def one(points, shift, normals, valid, pad_shift, seed, sigma_inv):
        return locomo.rank_scene(points, shift, normals, valid, pad_shift, seed, params, sigma_inv)

    fn = jax.vmap(one, in_axes=(0, 0, 0, 0, None, None, None)) if batched else one
    return jax.jit(fn)


@functools.cache
def _jitted_features(batched: bool, same_ball: bool):
    def one(points, valid, radius, normal_radius, cell_capacity):
        if same_ball:  # one walk of the cell grid gives both
            return ball_features(points, radius, valid=valid, cell_capacity=cell_capacity)
        z = zero_moment_shift(points, radius, valid=valid, cell_capacity=cell_capacity)
        return z, estimate_normals(points, normal_radius, valid=valid, cell_capacity=cell_capacity)

    def run(points, valid, radius, normal_radius, *, cell_capacity: int):
        if batched:
            return jax.vmap(lambda p, v: one(p, v, radius, normal_radius, cell_capacity))(points, valid)
        return one(points, valid, radius, normal_radius, cell_capacity)

    return jax.jit(run, static_argnames="cell_capacity")


def prepare_cloud(points, config: GraspConfig) -> np.ndarray:
    """The cloud LoCoMo ranks: finite rows, voxelised at `config.voxel_size` if set."""
    pts = np.asarray(points, np.float32)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        raise ValueError("the cloud has no finite points to grasp")
    warn_implausible(pts, radius=config.radius, voxel_size=config.leaf, bench_z=config.bench_z, stacklevel=4)
    if config.leaf is not None:
        pts = host.voxel(pts, config.leaf, check_units=False)
    return pts


def _features(clouds: np.ndarray, valid: np.ndarray, config: GraspConfig, batched: bool):
    """ZMS shift and normals, exact: the cell capacity is allocated from the fullest grid cell of
    every scene at both radii (`cell_capacity_for`), and grown if a run still cuts one."""
    radii = sorted({config.radius, config.normal_ball})
    fn = _jitted_features(batched, len(radii) == 1)

    def attempt(caps: Capacities) -> Attempt:
        z, nr = fn(clouds, valid, np.float32(config.radius), np.float32(config.normal_ball),
                   cell_capacity=caps.cell_capacity)
        flags = int(reduce_flags(z.flags) | reduce_flags(nr.flags))
        return Attempt((z.shift, nr.normal), flags, {})

    first = Capacities(cell_capacity=cell_capacity_for(clouds, radii, valid=valid))
    out, _ = run_growing(attempt, first, what="LoCoMo features")
    return jax.device_get(out)


def _sigma_inv(config: GraspConfig) -> np.ndarray:
    return np.eye(3, dtype=np.float32) / np.float32(config.sigma_m ** 2)


_CAPACITY: dict = {}
"""Last contact capacity that sufficed, by (config, shape): the next call starts there."""


def _run_rank(clouds, shift, normal, valid, config: GraspConfig, batched: bool, collisions: bool):
    """Candidates and scores; if a contact neighbourhood overflowed, rerun with a capacity that
    fits the largest (the kernel reports their sizes)."""
    pads = pad_zms(config.gripper, config.radius)
    n = clouds.shape[-2]
    memo = (config, clouds.shape)

    def attempt(caps: Capacities) -> Attempt:
        params = config.params(caps.contact_capacity, collisions)
        t0 = time.perf_counter()
        out = jax.block_until_ready(_jitted_rank(params, batched)(
            clouds, shift, normal, valid, pads, np.int32(config.seed), _sigma_inv(config)))
        elapsed = time.perf_counter() - t0
        out = jax.device_get(out)
        need = int(out.neighbourhood.max(initial=0))
        return Attempt((out, elapsed, params), int(reduce_flags(out.flags)), {"contact_capacity": need})

    first = Capacities(contact_capacity=_CAPACITY.get(memo, min(n, config.contact_capacity)))
    out, info = run_growing(attempt, first, limits={"contact_capacity": n}, what="LoCoMo ranking")
    _CAPACITY[memo] = info.capacities.contact_capacity
    return out


@functools.cache
def _jitted_collisions(params: locomo.LocomoParams):
    return jax.jit(functools.partial(locomo.candidate_collisions, params=params))


def _collider(g: locomo.Grasps, cloud, valid, params: locomo.LocomoParams, obstacles=None):
    """`collide(indices) -> (len,) int` reject reason (0 none, 4 collision with the cloud, 6
    unknown space: `obstacles` only) for candidates of `g` (flat indices), in fixed batches of
    COLLISION_BATCH (indices repeated to fill one), so it compiles once per shape."""
    fn = _jitted_collisions(params)
    cen, rot, wid = g.centre.reshape(-1, 3), g.rotation.reshape(-1, 3, 3), g.width.reshape(-1)
    if obstacles is not None:
        n_obs = next_pow2(max(len(obstacles), 1))
        obs = np.zeros((n_obs, 3), np.float32)
        obs[: len(obstacles)] = obstacles
        obs_valid = np.arange(n_obs) < len(obstacles)

    def collide(idx):
        sel = np.resize(idx, COLLISION_BATCH)
        hit = np.asarray(fn(cloud, valid, cen[sel], rot[sel], wid[sel]))[: len(idx)]
        code = np.where(hit, 4, 0)
        if obstacles is not None:
            unseen = np.asarray(fn(obs, obs_valid, cen[sel], rot[sel], wid[sel]))[: len(idx)]
            code = np.where(~hit & unseen, 6, code)
        return code

    return collide


COLLISION_BATCH = 256
"""Candidates tested for collision per step when ranking lazily."""


def _is_duplicate(picked, i, centre, rot, min_separation) -> bool:
    if min_separation <= 0 or not picked:
        return False
    cos_same = math.cos(math.radians(SAME_ANGLE_DEG))
    near = np.linalg.norm(centre[picked] - centre[i], axis=1) < min_separation
    # Closing axes are sign-free (the fingers are alike); approaches are not.
    axis = np.abs(rot[picked][:, :, 0] @ rot[i][:, 0]) > cos_same
    appr = rot[picked][:, :, 2] @ rot[i][:, 2] > cos_same
    return bool(np.any(near & axis & appr))


def _select(g: locomo.Grasps, cloud: np.ndarray, top_k: int, min_separation: float, timings: dict,
            collide=None) -> GraspSet:
    """Top-k by score. `collide(indices) -> bool array` tests candidates that `g` did not test
    for collision, best first, in batches, until top_k are found (lazy: the same top-k as
    testing all, for a fraction of the work)."""
    score = g.score.reshape(-1)
    valid = g.valid.reshape(-1).copy()
    reason = g.reason.reshape(-1).copy()
    order = np.argsort(-np.where(valid, score, -1.0), kind="stable")
    order = order[valid[order]]
    centre = g.centre.reshape(-1, 3)
    rot = g.rotation.reshape(-1, 3, 3)
    picked, checked = [], 0
    step = COLLISION_BATCH if collide is not None else max(len(order), 1)
    for start in range(0, len(order), step):
        batch = order[start: start + step]
        if collide is not None:
            code = collide(batch)
            hit = code > 0
            checked += len(batch)
            valid[batch[hit]] = False
            reason[batch[hit]] = code[hit]
        for i in batch:
            if len(picked) >= top_k:
                break
            if valid[i] and not _is_duplicate(picked, i, centre, rot, min_separation):
                picked.append(i)
        if len(picked) >= top_k:
            break
    picked = np.asarray(picked, int)
    rejected = {name: int(np.sum(reason == k + 1)) for k, name in enumerate(REASONS)}
    if collide is not None:  # only the tested candidates are known to be feasible
        untested = order[checked:]
        feasible = int(valid.sum() - len(untested))
        rejected["collision_untested"] = int(len(untested))
    else:
        feasible = int(valid.sum())
    return GraspSet(
        position=centre[picked], rotation=rot[picked],
        width=g.width.reshape(-1)[picked], score=score[picked],
        contact=g.contact.reshape(-1, 2)[picked], contacts=g.contacts.reshape(-1, 2)[picked],
        candidates=int(score.size), feasible=feasible, rejected=rejected, cloud=cloud,
        timings=timings, tip_shift=g.tip_shift.reshape(-1)[picked])


def _selection(config: GraspConfig, top_k, min_separation) -> tuple[int, float]:
    """(top_k, min_separation): the arguments where given, else the config's; checked."""
    top_k = config.top_k if top_k is None else capacity("top_k", top_k)
    min_separation = config.min_separation if min_separation is None else min_separation
    at_least("min_separation", min_separation)
    return top_k, float(min_separation)


def rank_grasps(points, config: GraspConfig = GraspConfig(), *, top_k: int | None = None,
                min_separation: float | None = None, exhaustive: bool = False,
                obstacles=None) -> GraspSet:
    """Rank parallel-jaw grasps on one cloud by LoCoMo.

    Args:
      points: (N, 3) cloud in a frame whose z is up and whose bench top is z = config.bench_z
        (base_link for `jaxzms scan` outputs).
      config: gripper, rho, candidate, scoring and selection settings.
      top_k, min_separation: override `config.top_k` / `config.min_separation` (0 keeps the
        exact ranking).
      exhaustive: test every candidate for collision (exact `feasible` and rejection counts).
        By default only the best-scored are tested, in batches of `COLLISION_BATCH`, until
        top_k pass: the same grasps, with `feasible` counting only tested candidates and
        `rejected["collision_untested"]` the rest.
      obstacles: (K, 3) more points the fingers and the palm must not sweep through, beside
        the cloud: the unknown space of `unknown_space` (no view saw it free). A candidate
        that meets only these is rejected as `unknown_space`. They are tested on the
        best-scored candidates lazily, whatever `exhaustive` says.

    Returns:
      GraspSet, best first.
    """
    top_k, min_separation = _selection(config, top_k, min_separation)
    t0 = time.perf_counter()
    cloud = prepare_cloud(points, config)
    valid = np.ones(len(cloud), bool)
    shift, normal = _features(cloud, valid, config, batched=False)
    t1 = time.perf_counter()
    g, rank_s, params = _run_rank(cloud, shift, normal, valid, config, batched=False,
                                  collisions=exhaustive)
    t2 = time.perf_counter()
    timings = {"features_s": t1 - t0, "rank_s": rank_s}
    if obstacles is not None and len(obstacles):
        collide = _collider(g, cloud, valid, params, np.asarray(obstacles, np.float32).reshape(-1, 3))
    else:
        collide = None if exhaustive else _collider(g, cloud, valid, params)
    result = _select(g, cloud, top_k, min_separation, timings, collide)
    timings["select_s"] = time.perf_counter() - t2
    timings["total_s"] = time.perf_counter() - t0
    return result


def rank_grasps_batch(clouds: list, config: GraspConfig = GraspConfig(), *, top_k: int | None = None,
                      min_separation: float | None = None) -> list[GraspSet]:
    """Rank several clouds in one vmapped call (padded to the largest, masked); arguments as
    `rank_grasps`."""
    top_k, min_separation = _selection(config, top_k, min_separation)
    if not len(clouds):
        raise ValueError("no clouds to rank")
    prepared = [prepare_cloud(c, config) for c in clouds]
    n = next_pow2(max(len(c) for c in prepared))
    pts = np.zeros((len(prepared), n, 3), np.float32)
    valid = np.zeros((len(prepared), n), bool)
    for b, c in enumerate(prepared):
        pts[b, : len(c)] = c
        valid[b, : len(c)] = True
    t0 = time.perf_counter()
    shift, normal = _features(pts, valid, config, batched=True)
    t1 = time.perf_counter()
    g, rank_s, _ = _run_rank(pts, shift, normal, valid, config, batched=True, collisions=True)
    timings = {"features_s": t1 - t0, "rank_s": rank_s, "scenes": len(prepared)}
    return [_select(jax.tree.map(lambda a, b=b: a[b], g), prepared[b], top_k, min_separation, timings)
            for b in range(len(prepared))]


def gripper_boxes(gripper: Gripper, width: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The gripper's boxes at a given opening, in the gripper frame: [(centre (3,), size (3,))]
    for finger 1, finger 2 and the palm (what the collision test keeps free of points)."""
    g = gripper
    z0, z1 = -g.finger_length, g.pad_height / 2
    fx = width / 2 + g.finger_thickness / 2
    finger = np.array([g.finger_thickness, g.pad_width, z1 - z0])
    palm = np.array(g.palm_size)
    return [(np.array([-fx, 0.0, (z0 + z1) / 2]), finger), (np.array([fx, 0.0, (z0 + z1) / 2]), finger),
            (np.array([0.0, 0.0, z0 - palm[2] / 2]), palm)]


def write_grasp_meshes(path, grasps: GraspSet, gripper: Gripper):
    """Write the top grasps' gripper boxes as one PLY triangle mesh (atomically), coloured from
    red (best) to blue."""
    import trimesh

    from jaxzms.io.atomic import atomic_open

    meshes = []
    k = len(grasps.score)
    for i in range(k):
        t = np.eye(4)
        t[:3, :3] = grasps.rotation[i]
        t[:3, 3] = grasps.position[i]
        colour = np.array([255 * (1 - i / max(k - 1, 1)), 40, 255 * i / max(k - 1, 1), 255], np.uint8)
        for centre, size in gripper_boxes(gripper, float(grasps.width[i])):
            local = np.eye(4)
            local[:3, 3] = centre
            box = trimesh.creation.box(extents=size, transform=t @ local)
            box.visual.face_colors = colour
            meshes.append(box)
    mesh = trimesh.util.concatenate(meshes) if meshes else trimesh.Trimesh()
    with atomic_open(path, "wb") as f:
        f.write(mesh.export(file_type="ply"))
    return path


def load_grasps(path) -> tuple[GraspSet, Gripper]:
    """Read a `jaxzms grasp` grasps.json back: (GraspSet without its cloud, the gripper).

    Raises ValueError naming the file (and for bad JSON its line and column, for a bad entry
    the grasp and the field) where it is not such a file."""
    from jaxzms.io.captures import read_json

    doc = read_json(path, "grasps")
    try:
        g = doc["gripper"]
        gripper = Gripper(**{**g, "palm_size": tuple(g["palm_size"])})
        rows = doc["grasps"]
        rot = np.array([quat_xyzw_to_matrix(r["quaternion_xyzw"]) for r in rows]).reshape(-1, 3, 3)
        gs = GraspSet(
            position=np.array([r["position"] for r in rows], float).reshape(-1, 3), rotation=rot,
            width=np.array([r["width"] for r in rows], float),
            score=np.array([r["score"] for r in rows], float),
            contact=np.array([r["contact_scores"] for r in rows], float).reshape(-1, 2),
            contacts=np.array([r["contact_points"] for r in rows], int).reshape(-1, 2),
            tip_shift=np.array([r.get("tip_shift", 0.0) for r in rows], float),
            candidates=int(doc["candidates"]), feasible=int(doc["feasible"]), rejected=doc["rejected"],
            cloud=np.zeros((0, 3), np.float32), timings=doc.get("timings_s", {}))
    except KeyError as err:
        raise ValueError(f"{path}: not a jaxzms grasps.json: no {err.args[0]!r} field") from None
    except (TypeError, ValueError, AttributeError) as err:
        raise ValueError(f"{path}: not a jaxzms grasps.json: a field has the wrong type or shape ({err})") \
            from None
    if not (np.all(np.isfinite(gs.position)) and np.all(np.isfinite(gs.rotation))):
        raise ValueError(f"{path}: grasp positions and quaternions must be finite")
    return gs, gripper


UNKNOWN_VOXEL = 0.004
"""Voxel edge of the free / unknown space map of `unknown_space`, m (coarser where the scene
would need more than `SPACE_VOXELS`)."""
SPACE_VOXELS = 300_000
"""Most voxels `unknown_space` maps before it coarsens its grid."""


@functools.cache
def _jitted_space(grid_shape: tuple, intrinsics, depth_min: float, depth_max: float):
    def run(points, valid, depth, poses, origin, voxel):
        grid = occupancy.Grid(origin, voxel, grid_shape)
        return occupancy.space_map(points, valid, depth, poses, intrinsics, grid, depth_min=depth_min,
                                   depth_max=depth_max, band=UNKNOWN_VOXEL)

    return jax.jit(run)


def unknown_space(cloud, depth, poses, intrinsics, config: GraspConfig = GraspConfig(), *,
                  depth_min: float = 0.2, depth_max: float = 10.0,
                  voxel: float = UNKNOWN_VOXEL) -> np.ndarray:
    """(K, 3) centres of the voxels near `cloud` that no view saw free and no cloud point
    occupies: what a grasp must not sweep through (`rank_grasps(..., obstacles=)`). A cloud
    in millimetres is refused (the grid would be enormous).

    The grid covers the cloud's bounding box grown by the gripper's open reach in x and y, from
    the bench top to the palm's height above the cloud (`kernels.occupancy`).

    Args:
      cloud: (N, 3) the sensed cloud, base_link; depth: (V, H, W) the views' z-depth, m;
        poses: (V, 4, 4) optical -> base_link; intrinsics: the views' `Intrinsics`.
    """
    g = config.gripper
    reach = g.stroke / 2 + g.finger_thickness + config.open_margin
    height = g.pad_height + g.finger_length + g.palm_size[2]
    cloud = np.asarray(cloud, np.float32)
    if len(cloud) and np.all(np.isfinite(cloud)):  # a wide scene (clutter) gets coarser voxels
        span = np.ptp(cloud, axis=0) + [2 * reach, 2 * reach, height]
        voxel = max(voxel, float(np.cbrt(np.prod(span) / SPACE_VOXELS)) * 1.05)
        if voxel > 0.02:
            raise ValueError(f"the cloud spans {np.ptp(cloud, axis=0).max():.3g} m: too wide for a "
                             "tabletop's unknown-space map (is it in millimetres?)")
    grid = occupancy.grid_around(cloud, voxel=voxel, margin_xy=reach, height=height, bench_z=config.bench_z,
                                 max_voxels=2 * SPACE_VOXELS)
    n = next_pow2(len(cloud))
    pts = np.zeros((n, 3), np.float32)
    pts[: len(cloud)] = cloud
    fn = _jitted_space(grid.shape, intrinsics, float(depth_min), float(depth_max))
    sm = fn(pts, np.arange(n) < len(cloud), np.asarray(depth, np.float32), np.asarray(poses, np.float32),
            grid.origin, np.float32(grid.voxel))
    return np.asarray(sm.centre)[np.asarray(sm.unknown)]


__all__ = [
    "COLLISION_BATCH", "GraspConfig", "GraspSet", "HOST_CHOSEN", "REASONS", "SAME_ANGLE_DEG",
    "SPACE_VOXELS", "UNKNOWN_VOXEL", "gripper_boxes", "load_grasps", "prepare_cloud", "rank_grasps",
    "rank_grasps_batch", "unknown_space", "write_grasp_meshes"
]
