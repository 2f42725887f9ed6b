"""Edge grasps: close across the thickness of a flat part where it overhangs the bench's side edge
(`GraspConfig.bench_y`), one finger above it, one below, approaching from outside the bench pitched
`push.EDGE_TILT` down (the cell's UR5 cannot execute a horizontal approach there). Push to the edge
(`jaxzms.grasping.push`) makes such overhangs of parts no other type can take where they lie (a
disk or a plate wider than the stroke).

A candidate (anchor x_a along the edge at y = e, outward normal n = +-y):
  - window: the cloud points beyond the edge within pad_width / 2 of x_a along it, from
    `EDGE_GAP` outside the edge to half a pad height past the grasp centre, which lies
    `push.edge_offset` outside the edge (the lower finger, open or closed, clears the bench's
    side face by `EDGE_GAP`);
  - the part's underside there is taken to be the bench plane: a part pushed flat along the
    bench slid on it (the views see only its top). Width = the window's top (its 90th height
    percentile, `TOP_PERCENTILE`: noisy depth's outliers left out) - bench_z; the window must be
    flat (`spread`, its 90th less its 10th height percentile, <= `FLAT_TOLERANCE` plus what
    noise of the window's own `height_noise` spreads, else what hangs below is not known) and
    one cluster (`push.clusters`);
  - rejected `no_pair` with fewer than `min_contacts` points in the window, a bite (how far
    the part reaches past the grasp centre) under `MIN_BITE`, a thickness under min_width, an
    opening at contact (`push.edge_opening`: the tilted pads meet the part's top and underside
    at their ends; the candidate's width) over stroke - 2 open_margin, or a centre beyond
    `push.REACH`;
  - pose: `push.edge_frame` (closing axis up, its top leaning toward the bench; finger 1
    below and outside; approach toward the bench, pitched down), centre halfway up the part.
    The tilted pads reach ~2.5 cm either side of the centre: the upper one's tip meets the top
    inboard, over the bench, where the window does not look (a part thicker there is met by
    the collision test); the window measures the thickness and flatness just past the edge;
  - score in (0, 1): exp(-|x_a - x_c| / CENTRE_SCALE) x bite / (bite + BITE_SCALE), x_c the
    part's centroid along the edge (least torque about the grasp) and a deeper bite held
    better.
The config's tilt limit does not apply (the approach is set by design); the bench test is this
type's own (every gripper box that reaches below the bench top, fingers open to the stroke and
closed to the width, lies at least `clearance` outside the edge). Collisions are the shared swept-
volume test against the cloud and the unknown space, less two kinds of unknown voxel:
  - beyond the bench's side edges and under no sensed point: the workcell is known to be free
    beside the bench (as its bench is known), so an unseen part there could only overhang from
    the bench, under a sensed top. (The floor lets the views see that space free where it
    lies in their frusta; aimed at the bench, they leave much of it outside them.)
  - in the grasped part's own shadow (under its sensed top: the part itself, on the bench
    plane). C_1, C_2 are 0; contacts are (points under the upper
pad, 0: the lower pad's are not seen).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from jaxzms.grasping import push
from jaxzms.grasping.config import GraspConfig
from jaxzms.grasping.feasibility import collider
from jaxzms.grasping.files import gripper_box_corners
from jaxzms.grasping.protocol import Candidates, GraspType, SensedScene
from jaxzms.kernels.locomo import Reject

EDGE_GAP = push.EDGE_GAP
"""The finger tips stop this far outside the bench's edge, m (`push.EDGE_GAP`)."""

MIN_BITE = push.MIN_BITE
"""Least reach of the part past the grasp centre, m (`push.MIN_BITE`)."""

FLAT_TOLERANCE = 0.004
"""Largest spread of heights in a window (`spread`) for the part there to count as flat, m."""

TOP_PERCENTILE = 90.0
"""A window's top height is this percentile of its points' (the part's top, seen from above; its
highest point would add a noisy depth's outliers to the thickness)."""


def spread(z: np.ndarray) -> float:
    """A window's height spread: its 90th percentile less its 10th. A D435's raw points at the
    side edge, 0.7-0.8 m from the views, scatter 1-2 mm about a plate's top: their full range
    (5-7 mm) would read a flat plate as uneven; a part with a step holds more than 10 % of its
    window on either level."""
    lo, hi = np.percentile(z, [10.0, 90.0])
    return float(hi - lo)


def height_noise(points: np.ndarray) -> float:
    """The rms noise of a window's heights, from each point's height less its nearest neighbour's
    in x, y (their median absolute difference / (0.6745 sqrt 2), a Gaussian's): a surface's own
    shape moves neighbours a millimetre apart little, noise moves each one. 0 for fewer than 3."""
    from scipy.spatial import cKDTree

    if len(points) < 3:
        return 0.0
    _, nn = cKDTree(points[:, :2]).query(points[:, :2], k=2)
    return float(np.median(np.abs(points[:, 2] - points[nn[:, 1], 2])) / (0.6745 * np.sqrt(2.0)))


NOISE_SPREAD = 2.563
"""A Gaussian's 90th-10th percentile spread in standard deviations: a window may spread this
times its `height_noise` more than `FLAT_TOLERANCE`."""

CENTRE_SCALE = 0.03
BITE_SCALE = 0.01
"""Score length scales (see the module docstring), m."""


def clears_bench(centre, rotation, config: GraspConfig, side: int, width: float | None = None) -> bool:
    """Every gripper box (fingers open to the stroke and, given, closed to `width`; palm) that
    reaches below the bench top plus clearance lies at least `clearance` outside the side edge."""
    edge = config.bench_y[1] if side > 0 else config.bench_y[0]
    openings = (config.gripper.stroke,) if width is None else (config.gripper.stroke, width)
    for local in gripper_box_corners(config.gripper, openings):
        corners = local @ np.asarray(rotation).T + centre
        if corners[:, 2].min() < config.bench_z + config.clearance and (
                (side * (corners[:, 1] - edge)).min() < config.clearance):
            return False
    return True


def own_shadow(unknown: np.ndarray, part: np.ndarray, voxel: float) -> np.ndarray:
    """(K,) bool: unknown voxel centres that lie under the sensed top of `part` ((N, 3) points:
    within `voxel` in xy of one of them, and not above the highest such)."""
    from scipy.spatial import cKDTree

    if not len(unknown) or not len(part):
        return np.zeros(len(unknown), bool)
    near = cKDTree(part[:, :2]).query_ball_point(unknown[:, :2], voxel)
    top = np.array([part[i, 2].max() if i else -np.inf for i in near])
    return unknown[:, 2] <= top + voxel / 2


def generate(scene: SensedScene, config: GraspConfig, exhaustive: bool = False) -> Candidates:
    """Edge candidates of one sensed scene, pose-, collision- and unknown-space tested."""
    t0 = time.perf_counter()
    g = config.gripper
    params = config.params(config.contact_capacity)
    pts = np.asarray(scene.cloud, np.float64)[np.asarray(scene.valid, bool)]
    label = push.clusters(pts) if len(pts) else np.zeros(0, int)
    rows = []  # (centre, rotation, width, score, reason, count, side, cluster)
    for side, edge in ((+1, config.bench_y[1]), (-1, config.bench_y[0])):
        s = side * (pts[:, 1] - edge) if len(pts) else np.zeros(0)
        over = (s > 0) & (label >= 0)
        if over.sum() < params.min_contacts:
            continue
        rot = push.edge_frame(side)
        xs = pts[over, 0]
        for xa in np.arange(xs.min(), xs.max() + 1e-9, g.pad_width / 2):
            near = over & (np.abs(pts[:, 0] - xa) <= g.pad_width / 2) & (s >= EDGE_GAP)
            first = near & (s <= EDGE_GAP + g.pad_height)  # the width first, then the centre from it
            top = np.percentile(pts[first, 2], TOP_PERCENTILE) if first.any() else config.bench_z
            centre = push.edge_grasp_centre(xa, side, max(top - config.bench_z, 0.0), config)
            offset = side * (centre[1] - edge)
            win = near & (s <= offset + g.pad_height / 2)
            count = int(win.sum())
            reason = int(Reject.NO_PAIR)
            top = np.percentile(pts[win, 2], TOP_PERCENTILE) if count else config.bench_z
            thick = max(top - config.bench_z, 0.0)
            centre = push.edge_grasp_centre(xa, side, thick, config)  # at this thickness
            offset = side * (centre[1] - edge)  # and the window, count and bite from it once more
            win = near & (s <= offset + g.pad_height / 2)
            count = int(win.sum())
            width = push.edge_opening(thick, config)  # the pads' opening at contact
            bite = (min(s[win].max(), offset + g.pad_height / 2) - offset) if count else 0.0
            cluster = int(np.bincount(label[win]).argmax()) if count else -1
            if (count >= params.min_contacts and len(np.unique(label[win])) == 1
                    and spread(pts[win, 2]) <= FLAT_TOLERANCE + NOISE_SPREAD * height_noise(pts[win])
                    and bite >= MIN_BITE
                    and g.min_width <= thick and width <= g.stroke - 2 * config.open_margin
                    and push.within_reach(centre)):
                reason = 0 if clears_bench(centre, rot, config, side, width) else int(Reject.BENCH)
            xc = pts[label == cluster, 0].mean() if cluster >= 0 else xa
            score = np.exp(-abs(xa - xc) / CENTRE_SCALE) * bite / (bite + BITE_SCALE)
            rows.append((centre, rot, max(width, 0.0), score if reason == 0 else 0.0, reason, count, cluster))
    m = len(rows)
    centre = np.array([r[0] for r in rows]).reshape(m, 3)
    rotation = np.array([r[1] for r in rows]).reshape(m, 3, 3)
    width = np.array([r[2] for r in rows], float)
    score = np.array([r[3] for r in rows], float)
    reason = np.array([r[4] for r in rows], np.int32)
    contacts = np.stack([np.array([r[5] for r in rows], np.int64), np.zeros(m, np.int64)], 1)
    cands = Candidates(centre=centre, rotation=rotation, width=width, score=score, valid=reason == 0,
                       reason=reason, contact=np.zeros((m, 2)), contacts=contacts, pose_tested=True,
                       extra=params)
    ok = np.flatnonzero(reason == 0)
    cloud = np.asarray(scene.cloud, np.float32)
    unknown = None
    if len(ok) and scene.unknown is not None and len(scene.unknown):
        unknown = np.asarray(scene.unknown, np.float64)
        spacing = _spacing(unknown)
        beyond = (unknown[:, 1] > config.bench_y[1]) | (unknown[:, 1] < config.bench_y[0])
        unknown = unknown[~beyond | own_shadow(unknown, pts, spacing)]  # the workcell's free space
    # Swept open to the stroke, as the trial opens it: with the approach pitched down, fingers
    # opened only to the width plus `open_margin` would sweep the upper tip through the part's top.
    open_params = dataclasses.replace(params, open_margin=g.stroke / 2)
    for k in {rows[i][6] for i in ok}:  # each part's candidates, less that part's own shadow
        mine = ok[[rows[i][6] == k for i in ok]]
        obs = None if unknown is None else unknown[~own_shadow(unknown, pts[label == k], spacing)]
        code = collider(cands, cloud, np.asarray(scene.valid, bool), open_params,
                        None if obs is None or not len(obs) else obs.astype(np.float32))(mine)
        reason[mine] = np.where(code > 0, code, 0)
    score = np.where(reason == 0, score, 0.0)
    return cands._replace(valid=reason == 0, reason=reason, score=score, collision_tested=True,
                          obstacles_tested=True, rank_s=time.perf_counter() - t0)


def _spacing(centres: np.ndarray) -> float:
    """The voxel edge of a set of voxel centres (their nearest-neighbour distance)."""
    from scipy.spatial import cKDTree

    if len(centres) < 2:
        return 0.004
    d, _ = cKDTree(centres).query(centres[: min(len(centres), 256)], k=2)
    return float(np.median(d[:, 1]))


GRASP_TYPE = GraspType(
    name="edge", generate=generate, takes_pushed=True,
    description="across a flat part's thickness where it overhangs the bench's side edge, approaching "
                "from outside the bench pitched 40 deg down (after a push to the edge)")


__all__ = [
    "BITE_SCALE", "CENTRE_SCALE", "EDGE_GAP", "FLAT_TOLERANCE", "GRASP_TYPE", "MIN_BITE", "NOISE_SPREAD",
    "TOP_PERCENTILE", "clears_bench", "generate", "height_noise", "own_shadow", "spread"
]
