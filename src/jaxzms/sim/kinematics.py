"""The workcell's UR5: forward and closed-form inverse kinematics on its DH model, the 2F-85's
coupling, and whether the arm can execute a grasp's motion (issue 37).

Frames (`sim.scene`): `base_link` (the cloud's frame, z up, bench top at z = 0); the DH base
frame turned by pi about z from it; tool0 = DH frame 6. The Robotiq 2F-85 sits on tool0 through
its coupling: the grasp centre (between the pad centres) lies `FLANGE_TO_GRASP` along tool0's z,
tool0's z is the approach and its x the closing axis (or minus it: the fingers are alike, so a
grasp has two wrist angles pi apart).

Inverse kinematics is Hawkins' closed form for the UR family ("Analytic Inverse Kinematics for
the Universal Robots UR-5/UR-10 Arms", 2013): shoulder (2 ways) x wrist (2) x elbow (2) = 8
branches, each NaN where the pose lies outside it (beyond reach, or the wrist centre inside
the shoulder's d4 cylinder). Everything is NumPy float64 on the host, vectorised over poses.

A grasp is executable (`grasp_motion`) when one branch and one of the two wrist angles reach
every waypoint of the trial's motion (pre-grasp `pregrasp_distance` back along the approach, the
approach, the grasp, the lift `lift_height` straight up, the shake's +-`shake_amplitude` corners
in x and y) within the joint limits, with no joint jumping more than `MAX_STEP` between
neighbouring waypoints (one branch, no flip), and with the arm's links (capsules of
`scene.LINK_RADIUS` along the DH links, as the workcell model has them: a real UR5's upper arm
sits ~0.14 m off that line, which this test does not model; and the D435 on tool0) at least
`LINK_CLEARANCE` above the bench and clear of the given points (the sensed cloud and unknown
space) at each waypoint.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from jaxzms.sim.scene import (
    BASE_IN_WORLD,
    BENCH_XY,
    CAMERA_MOUNT_RPY,
    CAMERA_MOUNT_XYZ,
    LINK_RADIUS,
    UR5_A,
    UR5_ALPHA,
    UR5_D,
)

FLANGE_TO_GRASP = 0.156
"""Distance from tool0 (the flange) to the grasp centre along the approach, m: the 2F-85's
coupling and body to its pad centres (the real mount; the trial's gripper body, palm back to pad
centre, is 0.145 m of it)."""

JOINT_LIMIT = 2 * math.pi
"""Every UR5 joint turns +-2 pi (the workcell model's range)."""

MAX_STEP = 1.0
"""Largest change of any joint between neighbouring waypoints of one motion, rad: more means the
path leaves the branch (a wrist flip turns joints 4 and 6 by ~pi) or passes a singularity (the
lift's 4 cm steps move the elbow by up to ~0.5 rad near the edge of reach)."""

LINK_CLEARANCE = 0.01
"""Least gap between an arm link's capsule and the bench top or a sensed point, m."""

BASE_RADIUS = 0.12
"""Unknown space within this horizontal distance of the base's axis, up to `BASE_TOP`, is what
the views cannot see behind the robot's own base and shoulder: not an obstacle
(`grasping.feasibility.arm_obstacles`), m."""
BASE_TOP = 0.16
"""The base and shoulder's top above the bench, m (the shoulder at d1 = 0.089 plus its radius)."""

@functools.cache
def camera_sphere() -> tuple[tuple[float, float, float], float]:
    """(centre (x, y, z) in tool0, radius), computed once: the sphere about the D435 housing box
    of `scene` (its `pos` turned by the camera mount), of the box's half diagonal."""
    from jaxzms.common.rotations import quat_to_matrix, rpy_to_quat

    mount = quat_to_matrix(rpy_to_quat(*CAMERA_MOUNT_RPY))
    centre = np.asarray(CAMERA_MOUNT_XYZ, float) + mount @ np.array(HOUSING_POS)
    return tuple(float(v) for v in centre), float(np.linalg.norm(HOUSING_HALF))


HOUSING_POS = (-0.013, 0.0, 0.0)
HOUSING_HALF = (0.0125, 0.045, 0.0125)
"""The D435 housing box in camera_link (`scene._arm_xml`): centre and half extents, m."""

BASE_FROM_DH = np.diag([-1.0, -1.0, 1.0, 1.0])
"""base_link from the DH base frame: pi about z."""


def dh_transform(theta, d, a, alpha) -> np.ndarray:
    """(..., 4, 4) standard DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    theta = np.asarray(theta, float)
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    z, o = np.zeros_like(theta), np.ones_like(theta)
    return np.stack([
        np.stack([ct, -st * ca, st * sa, a * ct], -1),
        np.stack([st, ct * ca, -ct * sa, a * st], -1),
        np.stack([z, z + sa, z + ca, z + d], -1),
        np.stack([z, z, z, o], -1)], -2)


def link_frames(q) -> np.ndarray:
    """(..., 7, 4, 4) the DH frames 0..6 in base_link for joint angles `q` (..., 6)."""
    q = np.asarray(q, float)
    frame = np.broadcast_to(BASE_FROM_DH, q.shape[:-1] + (4, 4))
    out = [frame]
    for i in range(6):
        frame = frame @ dh_transform(q[..., i], UR5_D[i], UR5_A[i], UR5_ALPHA[i])
        out.append(frame)
    return np.stack(out, -3)


def forward(q) -> np.ndarray:
    """(..., 4, 4) tool0 in base_link for joint angles `q` (..., 6)."""
    return link_frames(q)[..., 6, :, :]


def _wrap(x):
    return (np.asarray(x) + math.pi) % (2 * math.pi) - math.pi


def inverse(tool0) -> np.ndarray:
    """(..., 8, 6) joint angles in [-pi, pi) reaching tool0 poses (..., 4, 4) in base_link, one
    row per branch (shoulder, wrist, elbow signs); NaN rows where the pose is out of that branch.
    Near the wrist singularity (sin q5 ~ 0) q6 is set to 0 (any q6 with q4 absorbing it)."""
    t = np.linalg.inv(BASE_FROM_DH) @ np.asarray(tool0, float)  # in the DH base frame
    d1, d4, d5, d6 = UR5_D[0], UR5_D[3], UR5_D[4], UR5_D[5]
    a2, a3 = UR5_A[1], UR5_A[2]
    p = t[..., :3, 3]
    p05 = p - d6 * t[..., :3, 2]
    r = np.hypot(p05[..., 0], p05[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        phi = np.arccos(np.clip(d4 / r, -2, 2) * np.where(r >= d4, 1.0, np.nan))
        base = np.arctan2(p05[..., 1], p05[..., 0]) + math.pi / 2
        sols = []
        for s1 in (1, -1):
            q1 = base + s1 * phi
            c1, s1v = np.cos(q1), np.sin(q1)
            num = p[..., 0] * s1v - p[..., 1] * c1 - d4
            ok5 = np.abs(num) <= d6 + 1e-9
            q5a = np.arccos(np.clip(num / d6, -1, 1)) * np.where(ok5, 1.0, np.nan)
            for s5 in (1, -1):
                q5 = s5 * q5a
                sn5 = np.sin(q5)
                rot = t[..., :3, :3]  # rows: the base's x and y axes seen in frame 6
                u = -(rot[..., 0, 1] * s1v - rot[..., 1, 1] * c1)
                v = rot[..., 0, 0] * s1v - rot[..., 1, 0] * c1
                sing = np.abs(sn5) < 1e-9
                q6 = np.where(sing, 0.0, np.arctan2(u * np.sign(sn5), v * np.sign(sn5)))
                t01 = dh_transform(q1, d1, 0.0, UR5_ALPHA[0])
                t45 = dh_transform(q5, d5, 0.0, UR5_ALPHA[4])
                t56 = dh_transform(q6, d6, 0.0, UR5_ALPHA[5])
                t14 = np.linalg.inv(t01) @ t @ np.linalg.inv(t45 @ t56)
                p13 = (t14 @ np.array([0.0, -d4, 0.0, 1.0]))[..., :3]
                n13 = np.linalg.norm(p13[..., :2], axis=-1)  # the elbow plane is z of frame 1
                c3 = (p13[..., 0] ** 2 + p13[..., 1] ** 2 - a2**2 - a3**2) / (2 * a2 * a3)
                ok3 = np.abs(c3) <= 1 + 1e-9
                q3a = np.arccos(np.clip(c3, -1, 1)) * np.where(ok3, 1.0, np.nan)
                for s3 in (1, -1):
                    q3 = s3 * q3a
                    q2 = -np.arctan2(p13[..., 1], -p13[..., 0]) + np.arcsin(
                        np.clip(a3 * np.sin(q3) / n13, -1, 1))
                    t12 = dh_transform(q2, 0.0, a2, UR5_ALPHA[1])
                    t23 = dh_transform(q3, 0.0, a3, UR5_ALPHA[2])
                    t34 = np.linalg.inv(t12 @ t23) @ t14
                    q4 = np.arctan2(t34[..., 1, 0], t34[..., 0, 0])
                    sols.append(np.stack([q1, q2, q3, q4, q5, q6], -1))
    sols = np.stack(sols, -2)
    return _wrap(np.where(np.any(np.isnan(sols), axis=-1, keepdims=True), np.nan, sols))


def tool0_of_grasp(position, rotation, flip: bool = False) -> np.ndarray:
    """(..., 4, 4) tool0 poses holding grasps (position (..., 3), rotation (..., 3, 3): columns
    closing, y, approach) through the coupling; `flip` turns the wrist by pi about the approach."""
    rot = np.array(rotation, float)
    if flip:
        rot = rot * np.array([-1.0, -1.0, 1.0])
    out = np.zeros(rot.shape[:-2] + (4, 4))
    out[..., :3, :3] = rot
    out[..., :3, 3] = np.asarray(position, float) - FLANGE_TO_GRASP * rot[..., :, 2]
    out[..., 3, 3] = 1.0
    return out


@dataclasses.dataclass(frozen=True)
class ArmCheck:
    """Whether and how the UR5 executes grasps (`grasp_motion`).

    Attributes:
      ok: (K,) bool, some branch reaches every waypoint with the links clear.
      reason: (K,) str: "" (ok), "reach" (no branch and wrist reaches every waypoint within the
        limits without a jump), "arm_bench" (every reaching branch brings a link or the camera
        within LINK_CLEARANCE of the bench top), "arm_collision" (... of a sensed point).
      branch: (K,) int, the chosen branch (0-7, -1 where none), flip: (K,) bool, the wrist turned.
      joints: (K, W, 6) the chosen joint angles at each waypoint (NaN where none); waypoint 0 is
        the pre-grasp, `GRASP_WAYPOINT` the grasp, `LIFT_WAYPOINT` the top of the lift.
    """

    ok: np.ndarray
    reason: np.ndarray
    branch: np.ndarray
    flip: np.ndarray
    joints: np.ndarray


APPROACH_STEPS = 4
"""Waypoints from the pre-grasp to the grasp (inclusive of both)."""
LIFT_STEPS = 5
"""Waypoints from the grasp up to the top of the lift (exclusive of the grasp)."""
GRASP_WAYPOINT = APPROACH_STEPS - 1
LIFT_WAYPOINT = APPROACH_STEPS + LIFT_STEPS - 1
RECORDED_WAYPOINTS = (0, GRASP_WAYPOINT, LIFT_WAYPOINT)
"""The waypoints whose joints a grasp carries (`GraspSet.joints`): pre-grasp, grasp, top of the lift."""


def waypoints(position, rotation, trial) -> np.ndarray:
    """(K, W, 3) grasp-centre positions along the trial's motion: pre-grasp to grasp along the
    approach, the lift straight up, then the shake's four corners (+-A in x, then in y)."""
    pos = np.asarray(position, float).reshape(-1, 3)
    app = np.asarray(rotation, float).reshape(-1, 3, 3)[:, :, 2]
    s = np.linspace(0, 1, APPROACH_STEPS)
    approach = pos[:, None] - (1 - s)[None, :, None] * trial.pregrasp_distance * app[:, None]
    up = np.linspace(0, 1, LIFT_STEPS + 1)[1:]
    lift = pos[:, None] + up[None, :, None] * np.array([0.0, 0.0, trial.lift_height])
    top = lift[:, -1:]
    a = trial.shake_amplitude
    corners = np.array([[a, 0, 0], [-a, 0, 0], [0, a, 0], [0, -a, 0]])
    return np.concatenate([approach, lift, top + corners[None]], axis=1)


SAMPLE_SPACING = 0.01
"""Spacing of the points standing for a link's axis in the collision test, m; a link's gap is
the nearest sample's distance less its radius and half this spacing (never more than the true
gap to the capsule)."""


def _capsule_points(frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((..., L, 3) points along the links' axes (and the camera's centre), (L,) the radii to
    subtract: the link's radius plus half the samples' spacing)."""
    pts, radii = [], []
    for i in range(1, 6):  # the shoulder link stands on the base: not tested
        a, b = frames[..., i, :3, 3], frames[..., i + 1, :3, 3]
        length = math.hypot(UR5_A[i], UR5_D[i])
        n = max(2, math.ceil(length / SAMPLE_SPACING) + 1)
        for s in np.linspace(0, 1, n):
            pts.append(a + s * (b - a))
            radii.append(LINK_RADIUS[i] + 0.5 * length / (n - 1))
    centre, radius = camera_sphere()
    tool = frames[..., 6, :, :]
    pts.append((tool @ np.array([*centre, 1.0]))[..., :3])
    radii.append(radius)
    return np.stack(pts, -2), np.asarray(radii)


def link_clearance(q, obstacles=None) -> tuple[np.ndarray, np.ndarray]:
    """((...,) least height of the links' surfaces above the bench top where they are over it
    (+inf where none is: the bench box's xy, `scene.BENCH_XY`), (...,) least distance
    from the links' surfaces to the `obstacles` points (M, 3) or a cKDTree of them; +inf
    without them), m."""
    pts, radii = _capsule_points(link_frames(q))
    (x0, x1), (y0, y1) = ((lo - o, hi - o) for (lo, hi), o in zip(BENCH_XY, BASE_IN_WORLD[:2]))
    m = radii + LINK_CLEARANCE  # beside the bench, clear of its sides, a link may hang below its top
    over = ((pts[..., 0] >= x0 - m) & (pts[..., 0] <= x1 + m)
            & (pts[..., 1] >= y0 - m) & (pts[..., 1] <= y1 + m))
    bench = np.min(np.where(over, pts[..., 2] - radii, np.inf), axis=-1)
    if obstacles is None or (not hasattr(obstacles, "query") and not len(obstacles)):
        return bench, np.full(bench.shape, np.inf)
    from scipy.spatial import cKDTree

    tree = obstacles if hasattr(obstacles, "query") else cKDTree(np.asarray(obstacles, float).reshape(-1, 3))
    dist, _ = tree.query(pts.reshape(-1, 3))
    return bench, np.min(dist.reshape(pts.shape[:-1]) - radii, axis=-1)


def _nearest_turn(q, ref):
    """q shifted by whole turns toward ref, within the joint limits where possible."""
    q = q + 2 * math.pi * np.round((ref - q) / (2 * math.pi))
    return np.where(np.abs(q) > JOINT_LIMIT, q - 2 * math.pi * np.sign(q), q)


def branch_paths(way, rot, flip: bool, ref) -> tuple[np.ndarray, np.ndarray]:
    """((K, 8, W, 6) each branch's joint path through the waypoints `way` (K, W, 3) at the
    grasps' rotations `rot` (K, 3, 3), unwrapped from `ref`; (K, 8) bool: the branch reaches
    every waypoint within the limits without a jump over MAX_STEP)."""
    k, w = way.shape[:2]
    q = np.moveaxis(inverse(tool0_of_grasp(way, np.broadcast_to(rot[:, None], (k, w, 3, 3)), flip)), 2, 1)
    path = [_nearest_turn(q[:, :, 0], ref)]
    for i in range(1, w):
        path.append(_nearest_turn(q[:, :, i], path[-1]))
    path = np.stack(path, 2)
    path[..., 2] = _wrap(path[..., 2])  # the elbow within a half turn: past it the arm folds into itself
    with np.errstate(invalid="ignore"):
        ok = (np.all(np.isfinite(path), axis=(2, 3)) & np.all(np.abs(path) <= JOINT_LIMIT, axis=(2, 3))
              & np.all(np.abs(np.diff(path, axis=2)) <= MAX_STEP, axis=(2, 3)))
    return path, ok


def grasp_motion(position, rotation, trial, obstacles=None, home=None) -> ArmCheck:
    """`ArmCheck` of grasps (position (K, 3), rotation (K, 3, 3) in base_link) executed with the
    trial's motion (`trial`: pregrasp_distance, lift_height, shake_amplitude), the links tested
    against the bench and `obstacles` (M, 3) (the sensed cloud, unknown space). The reaching
    branches (and wrist angles) are tried from the one whose pre-grasp is nearest `home` (6,)
    (default: the scan's home pose); the first whose links stay clear is chosen. A grasp's
    reason is its farthest failure: arm_collision over arm_bench over reach."""
    pos = np.asarray(position, float).reshape(-1, 3)
    rot = np.asarray(rotation, float).reshape(-1, 3, 3)
    if len(rot) != len(pos):
        raise ValueError(f"grasp_motion: {len(pos)} positions but {len(rot)} rotations")
    if len(rot) and (np.abs(rot.transpose(0, 2, 1) @ rot - np.eye(3)).max() > 1e-6
                     or np.abs(np.linalg.det(rot) - 1).max() > 1e-6):
        raise ValueError("grasp_motion: rotations must be proper rotations (orthonormal, det +1)")
    return motion(waypoints(pos, rot, trial), rot, obstacles, home)


def motion(way, rotation, obstacles=None, home=None) -> ArmCheck:
    """`ArmCheck` of gripper paths: grasp-centre waypoints `way` (K, W, 3) at fixed rotations
    (K, 3, 3), base_link, in one branch (see `grasp_motion`; a push's path is one)."""
    from scipy.spatial import cKDTree

    from jaxzms.sim.scan_poses import HOME

    ref = np.asarray(HOME if home is None else home, float)
    way = np.asarray(way, float)
    rot = np.asarray(rotation, float).reshape(-1, 3, 3)
    k = len(way)
    w = way.shape[1]
    obstacles = None if obstacles is None else np.asarray(obstacles, float).reshape(-1, 3)
    tree = cKDTree(obstacles) if obstacles is not None and len(obstacles) else None
    reason = np.full(k, "reach", dtype=object)
    out = ArmCheck(ok=np.zeros(k, bool), reason=reason, branch=np.full(k, -1), flip=np.zeros(k, bool),
                   joints=np.full((k, w, 6), np.nan))
    options = []  # (grasp, branch, flip, cost, path) of every reaching branch and wrist
    for flip in (False, True):
        path, reach = branch_paths(way, rot, flip, ref)
        jj, bb = np.nonzero(reach)
        options.append((jj, bb, np.full(len(jj), flip), np.abs(path[jj, bb, 0] - ref).sum(-1), path[jj, bb]))
    jj, bb, ff, cost, paths = (np.concatenate(x) for x in zip(*options))
    order = np.lexsort((cost, jj))  # by grasp, cheapest first
    jj, bb, ff, paths = jj[order], bb[order], ff[order], paths[order]
    first = np.r_[0, np.flatnonzero(np.diff(jj)) + 1] if len(jj) else np.zeros(0, int)
    rank = np.arange(len(jj)) - np.repeat(first, np.diff(np.r_[first, len(jj)]))  # order within a grasp
    for r in range(int(rank.max()) + 1 if len(rank) else 0):  # the cheapest untried branch of each open grasp
        pick = np.flatnonzero((rank == r) & ~out.ok[jj])
        if not len(pick):
            break
        bench, gap = link_clearance(paths[pick], tree)  # (P, W)
        low = np.any(bench < LINK_CLEARANCE, axis=1)
        hit = ~low & np.any(gap < LINK_CLEARANCE, axis=1)
        g = jj[pick]
        reason[g[low & (reason[g] == "reach")]] = "arm_bench"
        reason[g[hit & np.isin(reason[g], ["reach", "arm_bench"])]] = "arm_collision"
        good = pick[~low & ~hit]
        g = jj[good]
        out.ok[g], reason[g], out.branch[g], out.flip[g] = True, "", bb[good], ff[good]
        out.joints[g] = paths[good]
    return out


__all__ = [
    "APPROACH_STEPS", "ArmCheck", "BASE_FROM_DH", "BASE_RADIUS", "BASE_TOP", "FLANGE_TO_GRASP",
    "GRASP_WAYPOINT", "HOUSING_HALF", "HOUSING_POS", "JOINT_LIMIT", "LIFT_STEPS", "LIFT_WAYPOINT",
    "LINK_CLEARANCE", "MAX_STEP", "RECORDED_WAYPOINTS", "SAMPLE_SPACING", "branch_paths", "camera_sphere",
    "dh_transform", "forward", "grasp_motion", "inverse", "link_clearance", "link_frames", "motion",
    "tool0_of_grasp", "waypoints",
]
