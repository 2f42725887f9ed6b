"""Top-down fingertip pinches across a part's width, with no surface normals.

For parts lower or thinner than the antipodal pairs can serve: a 10-20 mm bar lying on the
bench shows the camera its top and at most one side, a few points tall, so PCA normals on its
sides are dominated by the top and no pair falls inside the friction cone (experiment 14: every
candidate `no_pair` or `bench` on such parts, whatever the leaf or the ball). A pinch needs only
the footprint: straight down at an anchor, closing along one of `rotations` directions about z,
the pads opened around the points under them and the finger tips `tip_clearance` above the
bench. The shared tests (bench, swept-volume collisions with the cloud and with unknown space)
then apply as to any type, and physics-verified ranking orders them.

A candidate (anchor a, direction x = (cos t, sin t, 0)) in the gripper frame (x closing, y = z
cross x, z = straight down):
  - footprint: cloud points with |y| <= pad_width / 2 and |x| <= stroke / 2 around the anchor
    and at least `tip_contact` above the finger tips (the pads' part that can carry contact);
  - width: their extent along x, centre: its midpoint (the pads touch the outermost points);
  - rejected `no_pair` when the width exceeds the stroke less `open_margin`, falls below the
    gripper's `min_width`, or the contact band (highest footprint point less the tips' height
    plus `tip_contact`) is under `MIN_BAND`; `few_contacts` when fewer than `min_contacts`
    points lie within `contact_depth` of either pad plane.
  - score in (0, 1): exp(-d / CENTRE_SCALE) x band / (band + BAND_SCALE) x (1 - width /
    stroke), with d the footprint centre's distance in xy from the centroid of the anchor's
    part (`parts_2d`; in clutter, that part, not the whole cloud: a pinch near the centre of mass
    lifts with least torque, and one off a round part's centre line squeezes it out), a taller
    band held better, and across a part's narrow side before along its length.
  Points beyond the footprint window (the object going on under a finger) are left to the
  shared collision test, which rejects such a candidate.
  The footprint is the anchor's part (`parts_2d`: the points above the tips linked in xy at
  gaps up to the cut) and, within it, the run of points along the closing axis that holds the
  anchor, cut at gaps (`anchor_run`), so two neighbouring parts are not pinched as one, even
  where a slanted closing axis sees their projections interleave.
  C_1, C_2 are 0 (no contact scores) and the centre of an anchor with no footprint is its own
  xy (such candidates are invalid, `no_pair`).
"""

from __future__ import annotations

import math
import time

import numpy as np

from jaxzms.grasping.config import GraspConfig
from jaxzms.grasping.protocol import Candidates, GraspType, SensedScene
from jaxzms.kernels.locomo import Reject

MAX_ANCHORS = 128
"""Anchors per scene (fewer with a smaller `num_anchors`), drawn by the config's seed."""

MIN_BAND = 0.002
"""Least height of the footprint above the tips' contact limit, m."""

CENTRE_SCALE = 0.03
"""Distance from the part's centroid (xy) at which the score falls by 1/e, m."""

BAND_SCALE = 0.005
"""Contact band height at which the band factor is 1/2, m."""

GAP_LEAVES = 2.5
MIN_GAP = 0.006
"""A footprint is cut where consecutive points along the closing axis lie more than
max(GAP_LEAVES x leaf, MIN_GAP) apart: a neighbouring part beyond such a gap is not pinched
with the anchor's (the shared collision test then judges the finger in the gap)."""


def directions(rotations: int) -> np.ndarray:
    """(R, 3) closing axes about z, evenly over half a turn (the fingers are alike)."""
    t = np.arange(rotations) * math.pi / rotations
    return np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], axis=1)


def frames(axes: np.ndarray) -> np.ndarray:
    """(R, 3, 3) rotations, columns: closing axis, y = z cross x, approach z straight down."""
    z = np.broadcast_to(np.array([0.0, 0.0, -1.0]), axes.shape)
    return np.stack([axes, np.cross(z, axes), z], axis=2)


def anchor_run(xs: np.ndarray, gap: float) -> tuple[np.ndarray, np.ndarray]:
    """((M,) lo, (M,) hi): per row of `xs` (M, N) (+inf: no point), the extent of the run of
    points that holds the one nearest 0 (the anchor), runs cut where consecutive points along
    the closing axis are more than `gap` apart; +inf where a row has no point."""
    m, n = xs.shape
    srt = np.sort(xs, axis=1)
    with np.errstate(invalid="ignore"):  # inf - inf past the last point: not a gap
        cut = np.diff(srt, axis=1) > gap  # (M, N-1): a gap after point i
    cut &= np.isfinite(srt[:, 1:])
    idx = np.arange(n)
    begins = np.concatenate([np.ones((m, 1), bool), cut], 1)  # a run begins at point i
    nxt = np.concatenate([srt[:, 1:], np.full((m, 1), np.inf)], 1)
    finishes = np.concatenate([cut, np.zeros((m, 1), bool)], 1) | ~np.isfinite(nxt)  # ... ends at i
    starts = np.maximum.accumulate(np.where(begins, idx, 0), 1)
    ends = np.minimum.accumulate(np.where(finishes, idx, n - 1)[:, ::-1], 1)[:, ::-1]
    a = np.argmin(np.abs(srt), axis=1)
    rows = np.arange(m)
    return srt[rows, starts[rows, a]], srt[rows, ends[rows, a]]


def parts_2d(xy: np.ndarray, gap: float, tree=None) -> np.ndarray:
    """(N,) int labels of `xy` (N, 2): two points share one when a chain of points, each within
    `gap` of the next, joins them (single-linkage components in the plane); `tree`: a cKDTree
    of `xy` already built."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = len(xy)
    if n == 0:
        return np.zeros(0, np.int64)
    pairs = (tree if tree is not None else cKDTree(xy)).query_pairs(gap, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs), bool), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1].astype(np.int64)


def generate(scene: SensedScene, config: GraspConfig, exhaustive: bool = False) -> Candidates:
    """Pinch candidates (anchors x `config.rotations` directions) of one sensed scene; tilt and
    bench are left to the shared tests (`feasibility.pose_tests`), collisions too."""
    t0 = time.perf_counter()
    params = config.params(config.contact_capacity)
    g = config.gripper
    pts = np.asarray(scene.cloud, np.float64)[np.asarray(scene.valid, bool)]
    rots = frames(directions(config.rotations))
    r = len(rots)
    if not len(pts):
        m = 0
        anchors = np.zeros((0, 3))
    else:
        rng = np.random.default_rng(config.seed)
        m = min(MAX_ANCHORS, config.num_anchors, len(pts))
        anchors = pts[rng.choice(len(pts), m, replace=False)]
    tip_z = config.bench_z + params.tip_clearance + 0.0005  # the tips' height, a hair above the limit
    low = tip_z + params.tip_contact  # footprint points must lie above this
    gap = max(GAP_LEAVES * (config.voxel_size or 0.004), MIN_GAP)
    above = pts[pts[:, 2] >= low]
    centre = np.zeros((m, r, 3))
    width = np.zeros((m, r))
    score = np.zeros((m, r))
    reason = np.full((m, r), int(Reject.NO_PAIR), np.int32)
    counts = np.zeros((m, r, 2), np.int64)
    tops = np.full((m, r), low)
    if m and len(above):
        from scipy.spatial import cKDTree

        tree = cKDTree(above[:, :2])
        labels = parts_2d(above[:, :2], gap, tree)
        own = labels[tree.query(anchors[:, :2])[1]]  # the part under each anchor
        size = np.bincount(labels)
        part_xy = np.stack([np.bincount(labels, above[:, i]) / size for i in (0, 1)], 1)
        centroid = part_xy[own]  # (M, 2): each anchor's part's centroid
        same = labels[None, :] == own[:, None]  # (M, N)
        with np.errstate(invalid="ignore"):  # empty footprints: inf - inf
            rel = above[None, :, :2] - anchors[:, None, :2]  # (M, N, 2)
            for k, rot in enumerate(rots):
                x = rel @ rot[:2, 0]
                y = rel @ rot[:2, 1]
                foot = same & (np.abs(y) <= g.pad_width / 2) & (np.abs(x) <= g.stroke / 2)
                lo, hi = anchor_run(np.where(foot, x, np.inf), gap)
                foot = foot & (x >= lo[:, None]) & (x <= hi[:, None])  # the anchor's part only
                top = np.where(foot, above[None, :, 2], -np.inf).max(1)
                w = hi - lo
                mid = (hi + lo) / 2
                near_lo = foot & (x <= lo[:, None] + params.contact_depth)
                near_hi = foot & (x >= hi[:, None] - params.contact_depth)
                n = np.stack([near_lo.sum(1), near_hi.sum(1)], axis=1)
                band = top - low
                c_xy = anchors[:, :2] + mid[:, None] * rot[:2, 0]
                ok_pair = (np.isfinite(w) & (w <= g.stroke - params.open_margin) & (w >= g.min_width)
                           & (band >= MIN_BAND))
                ok_count = n.min(1) >= params.min_contacts
                few = np.where(ok_count, 0, int(Reject.FEW_CONTACTS))
                reason[:, k] = np.where(ok_pair, few, int(Reject.NO_PAIR))
                pad_z = tip_z + g.pad_height / 2  # pad centre: the tips at tip_z
                c_xy = np.where(np.isfinite(c_xy), c_xy, anchors[:, :2])  # empty footprints
                centre[:, k] = np.column_stack([c_xy, np.full(m, pad_z)])
                width[:, k] = np.where(np.isfinite(w), np.maximum(w, g.min_width), 0.0)
                d = np.linalg.norm(c_xy - centroid, axis=1)
                b = np.maximum(band, 0)
                s = np.exp(-d / CENTRE_SCALE) * b / (b + BAND_SCALE) * (1 - w / g.stroke)
                score[:, k] = np.where(reason[:, k] == 0, s, 0.0)
                counts[:, k] = n
                tops[:, k] = np.where(np.isfinite(top), top, low)
    valid = reason == 0
    # The pads' centres sit this far above the middle of the contact band (the part of the
    # footprint the pads can reach: from `low` to the top, or to the pads' upper edge).
    band_mid = (low + np.minimum(tops, tip_z + g.pad_height)) / 2
    shift = np.where(valid, np.maximum(centre[..., 2] - band_mid, 0.0), 0.0)  # 0: contact at mid-pad
    return Candidates(
        centre=centre.reshape(-1, 3), rotation=np.broadcast_to(rots, (m, r, 3, 3)).reshape(-1, 3, 3),
        width=width.reshape(-1), score=score.reshape(-1), valid=valid.reshape(-1),
        reason=reason.reshape(-1), contact=np.zeros((m * r, 2)),
        contacts=counts.reshape(-1, 2), rank_s=time.perf_counter() - t0, extra=params,
        tip_shift=shift.reshape(-1))


LOW = {"tip_clearance": 0.0015, "tip_contact": 0.002}
"""The settings the planner retries where the given ones find no pinch: the tips 2 mm above the
bench (not 3.5) and the contact from 2 mm above them (not 4), so a part under ~9.5 mm (the
defaults' least footprint top: 3.5 + 4 + MIN_BAND) can be pinched. The bench's height is known
to the cloud's frame (bench registration: <= 0.02 mm per view, experiment 18) and the UR5's
repeatability is 0.1 mm; physics judges the grasp."""

THIN = {"tip_clearance": 0.0015, "tip_contact": 0.0005}
"""The planner's second retry, after `LOW`: the tips as low (2 mm above the bench: the bench test's
clearance) and the contact from 0.5 mm above them, for sticks 4.5-6 mm thick lying on the bench
(the pads meet a round stick at its equator, 2.3-3 mm up). Measured in physics, pinched at the
centre in 12 directions with the tips 1.5 and 2.5 mm up: a 6 mm organic stick held in 9 and 7 of
them (the 3 along it collided), a bent 5.3 mm one in 3 and 3. Tried only where `LOW` found
nothing."""

GRASP_TYPE = GraspType(
    name="pinch", generate=generate, retries=(("low", LOW), ("thin", THIN)),
    description="top-down fingertip pinches across the footprint, tips tip_clearance + 0.5 mm above the "
                "bench (no normals); retried lower for parts under ~9.5 mm")


__all__ = [
    "BAND_SCALE", "CENTRE_SCALE", "GAP_LEAVES", "GRASP_TYPE", "LOW", "MAX_ANCHORS", "MIN_BAND", "MIN_GAP",
    "THIN", "anchor_run", "directions", "frames", "generate", "parts_2d"
]
