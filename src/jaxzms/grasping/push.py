"""Push to the edge, planned from the sensed cloud: for an object no grasp takes where it lies
(a plate or a disk wider than the stroke, too thin for a pinch), slide it along the bench until
part of it overhangs the bench's side edge, where the `edge` grasp type closes across its
thickness (`candidates/edge.py`). Nothing here reads the true meshes.

The cloud is cut into objects (`clusters`: points linked within `LINK`). A cluster can be pushed
when its height above the bench is at least `MIN_HEIGHT` (the fingers must find a face to push,
tips `TIP_HEIGHT` above the bench) and the `edge` grasp's opening on it (`edge_opening`) at most
the stroke less two open margins. For each such cluster and each direction (`DIRECTIONS`, turns off
the perpendicular of each side edge in `GraspConfig.bench_y`), the plan is:

  - the gripper comes straight down, open, its closing axis across the push, behind the
    cluster (the fingers `START_GAP` behind the rearmost point they will meet), so the two open
    fingers cradle it as a fork (two contacts either side of its centre line: a round object
    does not slip off a fork as it does off one finger); an object narrower than the fork is
    pushed by the closed fingers (`fork_contact`);
  - it moves along the direction until the cluster's outermost point is `overhang` past the
    edge: `OVERHANG`, or less where the cluster's centre would come within `KEEP_ON` of the
    edge (so it does not tip off), and no plan where that is under the edge grasp's centre's
    distance from the edge (`edge_offset`) plus `MIN_BITE`;
  - a direction is refused when another cluster's points lie where the fingers come down, in
    the corridor the fingers and the palm sweep, or in the pushed part's own footprint swept
    as far (a neighbour would be shoved ahead, maybe off the bench), or the push or the edge
    grasp after it would leave the gripper's reach (`REACH`), or (with `arm`) the workcell's
    UR5 cannot execute the push (down at the start, along the push, up at the end, in one
    branch, links clear of the bench and the cloud: `sim.kinematics.motion`) or the edge grasp
    after it (`sim.kinematics.grasp_motion` with the trials' motion). The edge grasp's approach
    is pitched `EDGE_TILT` below the horizontal for that arm: a horizontal one is never
    executable (its pre-grasp 10 cm out from the side edge is past reach, and at any shorter one
    the forearm dips to the bench's edge); pitched 40 deg it is for |x| <= ~0.35 m along either
    side edge, so a push whose part would end beyond that is not planned.

Among the feasible plans the shortest push wins. The physics of the push is
`jaxzms.sim.pushing.run_push`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from jaxzms.grasping.config import GraspConfig

LINK = 0.01
"""Cloud points closer than this belong to one object, m."""

MIN_POINTS = 20
"""Clusters with fewer points are noise, not objects."""

MIN_HEIGHT = 0.006
"""Lowest object top above the bench that the fingers can push (tips `TIP_HEIGHT` up), m."""

TIP_HEIGHT = 0.003
"""The finger tips' height above the bench during the push, m."""

START_GAP = 0.02
"""The fingers come down this far behind the cluster's rearmost point, m."""

OVERHANG = 0.04
"""How far the cluster's outermost point is pushed past the edge, m: past the `edge` grasp's
bite, short of where its pitched lower finger, reaching up from under the part, crosses the
part's top (~5 cm out for a 10 mm plate, 4.5 cm for a 6 mm one: the collision test refuses a
plate further out)."""

MIN_BITE = 0.015
"""The `edge` grasp needs the part to reach this far past its grasp centre (away from the
bench), m. Measured in physics (a 200 x 10 mm disk, the centre 5 mm out, 3 trials each, nominal
and noisy): a bite of 1.5 cm (2 cm over the edge) 5 of 6 held, 2-4.5 cm 24 of 24."""

KEEP_ON = 0.03
"""The cluster's centroid stays at least this far inside the edge, m."""

CORRIDOR_MARGIN = 0.01
"""Other objects' points this close to the swept fingers or palm refuse the direction, m."""

REACH = 0.85
"""Largest horizontal distance of a push's path and of the edge grasp's centre from the base's
axis, m: a quick bound at the gripper's centre, without the arm test (`plan_push(arm=False)`);
with it, `sim.kinematics` decides (and refuses far more: the edge grasp reaches |x| <= ~0.35 m)."""

EDGE_GAP = 0.005
"""The `edge` grasp's finger tips stop this far outside the bench's edge, m."""

DIRECTIONS = tuple(math.radians(t) for t in (0.0, 15.0, -15.0, 30.0, -30.0, 50.0, -50.0))
"""Push directions: these turns off each side edge's outward normal, rad. The shortest feasible
one is taken; 15 deg ends a part from the object place (x ~0.4 m) at x ~0.28 m, inside the
pitched edge grasp's reach and in the scan's views, where a 30 deg push left the library's disk
at x 0.15 m beside the robot's base, at the D435 views' left invalid band (2026-12-24)."""


class PushPlan(NamedTuple):
    """A push, base_link (the cloud's frame).

    Attributes:
      start: (3,) gripper centre (between the pads) where the push begins, at push height.
      direction: (3,) unit, horizontal.
      distance: the push's length, m.
      rotation: (3, 3) gripper frame (columns: closing axis across the push, y, approach down).
      edge: +1 or -1, the side edge it pushes toward (y = bench_y[1] or bench_y[0]).
      overhang: how far the cluster's outermost point should end past the edge, m.
      cluster: (N,) bool, the cloud points of the object pushed.
      closed: the fingers push closed (the object is narrower than the open fork), else open.
    """

    start: np.ndarray
    direction: np.ndarray
    distance: float
    rotation: np.ndarray
    edge: int
    overhang: float
    cluster: np.ndarray
    closed: bool = False


def fork_contact(rel: np.ndarray, d: np.ndarray, gripper) -> tuple[float, bool] | None:
    """(the rearmost point along `d` that the fingers meet, closed): `rel` (N, 3) the object's
    points about its centroid. The open fingers (inner faces stroke / 2 either side of the
    push line) meet the points in their bands; an object that would pass between them is
    pushed by the closed fingers (|lateral| <= finger_thickness). None: neither meets it."""
    lat = np.abs(rel @ np.array([-d[1], d[0], 0.0]))
    s = rel @ d
    g = gripper
    band = (lat >= g.stroke / 2) & (lat <= g.stroke / 2 + g.finger_thickness)
    if band.any():
        return float(s[band].min()), False
    band = lat <= g.finger_thickness
    return (float(s[band].min()), True) if band.any() else None


def clusters(cloud: np.ndarray, link: float = LINK) -> np.ndarray:
    """(N,) int label of each point's connected cluster (points linked within `link`), -1 for
    clusters of fewer than `MIN_POINTS` points."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pts = np.asarray(cloud, np.float64).reshape(-1, 3)
    if not len(pts):
        return np.zeros(0, int)
    pairs = cKDTree(pts).query_pairs(link, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(pts), len(pts)))
    _, label = connected_components(graph, directed=False)
    sizes = np.bincount(label)
    return np.where(sizes[label] >= MIN_POINTS, label, -1)


def push_frame(direction: np.ndarray) -> np.ndarray:
    """(3, 3) gripper frame for a push along `direction` (horizontal): closing axis across it,
    approach straight down."""
    d = np.asarray(direction, float)
    x = np.array([-d[1], d[0], 0.0])
    z = np.array([0.0, 0.0, -1.0])
    return np.stack([x, np.cross(z, x), z], axis=1)


def _corridor_clear(others: np.ndarray, obj: np.ndarray, start: np.ndarray, d: np.ndarray,
                    distance: float, config: GraspConfig) -> bool:
    """No point of `others` where the open fingers come down at `start`, in the corridor the
    fingers and the palm sweep along `d` for `distance`, or in the footprint of the pushed
    part `obj` swept along `d` as far (it would shove a neighbour ahead of it, maybe off the
    bench)."""
    if not len(others):
        return True
    g = config.gripper
    lat = np.array([-d[1], d[0], 0.0])
    rel = others - start
    s = rel @ d  # along the push
    t = rel @ lat
    m = CORRIDOR_MARGIN
    half_fingers = g.stroke / 2 + g.finger_thickness + m
    palm_z = config.bench_z + TIP_HEIGHT + g.pad_height / 2 + g.finger_length - m  # the palm's underside
    fingers = ((s >= -g.pad_width / 2 - m) & (s <= distance + g.pad_width / 2 + m)
               & (np.abs(t) <= half_fingers))
    palm = ((s >= -g.palm_size[1] / 2 - m) & (s <= distance + g.palm_size[1] / 2 + m)
            & (np.abs(t) <= g.palm_size[0] / 2 + m) & (others[:, 2] >= palm_z))
    po, to = (obj - start) @ d, (obj - start) @ lat  # the part's own swept footprint
    part = ((s >= po.min() - m) & (s <= po.max() + distance + m) & (t >= to.min() - m) & (t <= to.max() + m))
    return not np.any(fingers | palm | part)


EDGE_TILT = math.radians(40.0)
"""The `edge` grasp's approach, pitched this far below the horizontal (toward the bench, from
above its side), rad. Its closing axis is then tilted as far from the part's normal: the pads
(friction 1) hold it where tan(EDGE_TILT) < 1, the part turning in the pads as they lift it (in
physics: a 200 x 10 mm disk 3.3-5 cm over either edge, |x| <= 0.3 m, nominal and noisy poses all
held at 40 and 45 deg). The tilt is what makes it executable by the cell's UR5 (see the module
docstring): along either side edge, for 6-17 mm plates, 30 deg reaches |x| <= ~0.28 m, 40 deg
~0.35 m, 45 deg ~0.38 m."""


def edge_frame(side: int, tilt: float = EDGE_TILT) -> np.ndarray:
    """(3, 3) the `edge` grasp's frame at the `side` edge (+1: bench_y[1]): columns: closing axis
    (up, its top leaning `tilt` toward the bench), y = approach x closing axis, approach toward
    the bench (-side along y) pitched `tilt` down. Finger 1 (at -closing) is the lower, outer one."""
    c, s = math.cos(tilt), math.sin(tilt)
    x = np.array([0.0, -side * s, c])
    z = np.array([0.0, -side * c, -s])
    return np.stack([x, np.cross(z, x), z], axis=1)


def edge_opening(thickness: float, config: GraspConfig, tilt: float = EDGE_TILT) -> float:
    """The pads' opening (along the closing axis) where the `edge` grasp's tilted pads meet a flat
    part `thickness` thick: the upper pad's tip on its top, the lower pad's outer end under it,
    (thickness + pad_height sin tilt) / cos tilt (the part may turn in the pads after), m."""
    return (thickness + config.gripper.pad_height * math.sin(tilt)) / math.cos(tilt)


def edge_offset(side: int, thickness: float, config: GraspConfig, tilt: float = EDGE_TILT) -> float:
    """The least distance from the side edge, outward, of an `edge` grasp's centre (half a part
    `thickness` thick up) such that every gripper box (`files.gripper_boxes`) that reaches below
    the bench top plus `clearance` lies `EDGE_GAP` outside the edge, open to the stroke and at
    the contact's opening (`edge_opening`) alike (the lower finger moves toward the bench as it
    closes), m."""
    from jaxzms.grasping.files import gripper_box_corners

    rot = edge_frame(side, tilt)
    need = -math.inf
    openings = (config.gripper.stroke, edge_opening(thickness, config, tilt))
    for local in gripper_box_corners(config.gripper, openings):
        corners = local @ rot.T
        low = corners[:, 2] + thickness / 2 < config.clearance
        if low.any():
            need = max(need, float((-side * corners[low, 1]).max()) + EDGE_GAP)
    return max(need, EDGE_GAP)


def edge_grasp_centre(x: float, side: int, thickness: float, config: GraspConfig) -> np.ndarray:
    """(3,) the `edge` type's grasp centre at x along the side edge `side` (+1: bench_y[1]) for a
    part `thickness` thick lying on the bench: `edge_offset` outside the edge, halfway up."""
    edge_y = config.bench_y[1] if side > 0 else config.bench_y[0]
    return np.array([x, edge_y + side * edge_offset(side, thickness, config), config.bench_z + thickness / 2])


def within_reach(*xy) -> bool:
    """Every (2,) point within `REACH` of the base's axis."""
    return all(np.hypot(*np.asarray(p, float)[:2]) <= REACH for p in xy)


PUSH_LIFT = 0.10
"""The gripper comes down to a push's start from, and leaves its end to, this height above, m."""


def arm_executes(start, end, rotation, grasp_at, side: int, config: GraspConfig, cloud) -> bool:
    """The UR5 executes the push from `start` to `end` (gripper `rotation`) and the `edge`
    grasp at `grasp_at` (3,) on the `side` edge after it, links clear of the bench and `cloud`."""
    from jaxzms.sim import kinematics
    from jaxzms.sim.trial_world import TrialConfig

    up = np.array([0.0, 0.0, PUSH_LIFT])
    along = [start + s * (end - start) for s in np.linspace(0, 1, 6)]
    way = np.stack([start + up, *along, end + up])[None]
    if not kinematics.motion(way, rotation[None], cloud).ok[0]:
        return False
    trial = TrialConfig(gripper=config.gripper)
    return bool(kinematics.grasp_motion(np.asarray(grasp_at, float)[None], edge_frame(side)[None], trial,
                                        cloud).ok[0])


SEEN_FRACTION = 0.5
"""With `plan_push(seen=)`, at least this fraction of the pushed part's predicted overhang must
lie where a view sees (the edge grasp after the push is planned on the next scan's cloud)."""


def plan_push(cloud, config: GraspConfig = GraspConfig(), *, arm: bool = True, seen=None) -> PushPlan | None:
    """The shortest feasible push of a cluster of `cloud` ((N, 3), base_link) to a side edge,
    or None (see the module docstring; `arm`: also the UR5's kinematics test; `seen`: a
    callable (M, 3) points -> (M,) bool, where the scan's views see, e.g. from
    `sensing.views_see`: a push is refused where less than `SEEN_FRACTION` of the part's
    overhang, the cluster moved along it, would be seen. On a D435 the views' left invalid
    band falls on the bench's -y side edge: the disk's overhang there was never in the cloud)."""
    pts = np.asarray(cloud, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"plan_push needs an (N, 3) cloud, got shape {pts.shape}")
    pts = pts[np.all(np.isfinite(pts), axis=1)]  # as the ranking does: non-finite rows dropped
    if not len(pts):
        return None
    g = config.gripper
    label = clusters(pts)
    span = g.stroke - 2 * config.open_margin
    best = None
    for k in np.unique(label[label >= 0]):
        mine = label == k
        obj, rest = pts[mine], pts[~mine]  # the arm's test sees every other point,
        others = pts[~mine & (label >= 0)]  # the corridor's no speck of noise (-1): it shoves nothing
        height = obj[:, 2].max() - config.bench_z
        if height < MIN_HEIGHT or edge_opening(height, config) > span:  # the edge grasp must span it
            continue
        centroid = obj.mean(0)
        min_overhang = {e: edge_offset(e, height, config) + MIN_BITE for e in (1, -1)}
        for side, edge_y in ((+1, config.bench_y[1]), (-1, config.bench_y[0])):
            n = np.array([0.0, side, 0.0])
            for turn in DIRECTIONS:
                d = np.array([-side * math.sin(turn), side * math.cos(turn), 0.0])
                front = (obj - centroid) @ n  # along the edge's normal
                room = side * (edge_y - centroid[1]) - KEEP_ON  # the centroid's travel along n
                overhang = min(OVERHANG, front.max() - KEEP_ON)
                need = side * (edge_y - centroid[1]) - front.max() + overhang  # outermost point's
                if overhang < min_overhang[side] or need <= 0 or need > room + 1e-9:
                    continue
                contact = fork_contact(obj - centroid, d, g)
                if contact is None:
                    continue
                rear, closed = contact
                distance = need / float(d @ n) + START_GAP
                start = centroid + (rear - START_GAP - g.pad_width / 2) * d
                start[2] = config.bench_z + TIP_HEIGHT + g.pad_height / 2
                end = start + distance * d
                grasp_at = edge_grasp_centre((centroid + (distance - START_GAP) * d)[0], side, height, config)
                if not within_reach(start, end, grasp_at):
                    continue
                if not _corridor_clear(others, obj, start, d, distance, config):
                    continue
                if best is not None and distance >= best.distance:
                    continue
                if seen is not None:
                    moved = obj + (distance - START_GAP) * d
                    tip = moved[side * (moved[:, 1] - edge_y) > 0]
                    if not len(tip) or np.mean(seen(tip)) < SEEN_FRACTION:
                        continue
                if arm and not arm_executes(start, end, push_frame(d), grasp_at, side, config, rest):
                    continue
                best = PushPlan(start, d, float(distance), push_frame(d), side, float(overhang), mine, closed)
    return best


__all__ = [
    "CORRIDOR_MARGIN", "DIRECTIONS", "EDGE_TILT", "KEEP_ON", "LINK", "MIN_BITE", "MIN_HEIGHT", "MIN_POINTS",
    "OVERHANG", "EDGE_GAP", "PUSH_LIFT", "SEEN_FRACTION", "arm_executes", "edge_frame", "edge_grasp_centre",
    "edge_offset",
    "edge_opening", "within_reach",
    "PushPlan", "REACH", "START_GAP", "TIP_HEIGHT", "clusters", "fork_contact", "plan_push", "push_frame"
]
