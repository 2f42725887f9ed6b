"""LoCoMo (Local Contact Moment) grasp candidates and scores for a parallel-jaw gripper.

Thesis 2.5-2.6 (Adjigble et al. 2018): for a finger placed on the object, every object point X
under its pad (projected perpendicularly onto the pad plane) is compared with the pad's own ZMS
at that spot, eps = n_rho(X) - n_rho(finger), by

    C_rho = phi(eps; 0, Sigma) / phi(0; 0, Sigma) = exp(-eps^T Sigma^-1 eps / 2)

(eq. 2.5: a perfect fit scores 1); C_i is the mean of C_rho over the N_S object points under
finger i (eq. 2.8) and a grasp's rank is R = k * prod_i C_i^w_i with sum w_i = 1 (eq. 2.9; k = 1).

Candidates: anchor points drawn from a seed; for each, the partners whose chord is antipodal
within the friction cone (|n . chord| >= cos(cone) at both ends, normals from PCA so their sign
does not matter) and whose length fits the stroke, most antipodal first; `rotations` approach
directions about each chord, spread over +-max_tilt around the most downward one. A grasp is
rejected where a finger (the volume it sweeps from the pre-grasp opening, contact + open_margin,
to the contact), the palm or the bench meets it, where it approaches more than max_tilt from
straight down, or where a pad has fewer than `min_contacts` object points under it.

The gripper is any object with the attributes of `jaxzms.sim.gripper_specs.Gripper` (static: it is part
of the compiled function); the pads' ZMS is an array input. Everything has fixed shapes with
masks, so one scene's ranking jits and vmaps over scenes.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxzms.kernels.checks import float32_kernel
from jaxzms.kernels.gripper_sweep import (
    bench_and_tilt,
    candidate_collisions,
    lowest_point,
    map_chunks,
    map_valid_first,
    pad_reach,
    swept_collisions,
    tip_shift,
)
from jaxzms.kernels.hashing import hash_keys
from jaxzms.kernels.overflow import Overflow, flag, is_exact
from jaxzms.kernels.pad_scores import PairFrames, pad_contact_scores, pose_scores, soft_window


class Reject(enum.IntEnum):
    """Why a candidate was rejected: the first failed test (`Grasps.reason`), 0 where it passed.
    Reported by name (`reject_name`: "no_pair", "tilt", ...); the values are what the kernels
    write, so they never change."""

    OK = 0
    NO_PAIR = 1
    TILT = 2
    BENCH = 3
    COLLISION = 4
    FEW_CONTACTS = 5
    UNKNOWN_SPACE = 6
    """Set by the host's lazy test (`grasping.feasibility.collider` with obstacles): the fingers
    or the palm would sweep space no view saw free."""
    REACH = 7
    """Set by the host's arm test (`grasping.feasibility.arm_tester`, `sim.kinematics`): no UR5
    branch reaches the pre-grasp, grasp, lift and shake within the joint limits."""
    ARM_BENCH = 8
    """... every reaching branch brings a link or the camera within 1 cm of the bench top."""
    ARM_COLLISION = 9
    """... every reaching branch brings a link or the camera within 1 cm of a sensed point or
    of unknown space."""

    @property
    def label(self) -> str:
        """The name reports use: "no_pair", "tilt", "bench", "collision", "few_contacts"."""
        return self.name.lower()


@dataclasses.dataclass(frozen=True)
class LocomoParams:
    """Static parameters of candidate generation and scoring (lengths in metres, angles in rad):
    the compiled kernel's, hashed into its cache key. Users set them through the host's
    `jaxzms.grasping.GraspConfig` (`GraspConfig.params`), which adds rho, the voxel leaf and the
    selection.

    Attributes:
      gripper: a `jaxzms.sim.gripper_specs.Gripper`.
      num_anchors: anchor points drawn per scene.
      partners: partner points kept per anchor (the most antipodal).
      rotations: approach directions per point pair.
      friction: Coulomb coefficient mu of the antipodal test; the friction cone's half angle is
        atan(mu) (`cone`).
      max_tilt_deg: largest angle of the approach from straight down (-z of the cloud's frame),
        degrees (`max_tilt` in radians).
      contact_depth: an object point is under a pad when it lies within this distance in front of
        the pad plane (towards the other finger) or `clearance` behind it.
      clearance: free space a finger, the palm and the bench keep from the cloud.
      min_contacts: fewest object points under each pad.
      contact_capacity: most cloud points gathered within `pad_reach` of each pad centre
        (overflow flagged; `Grasps.neighbourhood` tells what would have sufficed).
      collisions: test collisions in `score_grasps` (static); off, test only chosen candidates
        with `candidate_collisions` (the host ranks lazily that way).
      open_margin: pre-grasp opening beyond the contact on each side (capped by the stroke);
        the finger boxes sweep from there to the contact.
      bench_z: height of the bench top in the cloud's frame (base_link: 0).
      weights: (w_1, w_2) of eq. 2.9.
      centroid_sigma: optional length scale of the centroid weight exp(-d^2 / 2 s^2), d the
        grasp centre's distance to the cloud's centroid (the thesis's proposal, for single
        homogeneous objects); None for none.
      fingertip: fingertip grasps: a candidate whose fingers or palm would reach below the
        bench top plus `clearance` is drawn back along its approach until its lowest point
        keeps `tip_clearance` from the bench, so the pads' lower part carries the contact
        (parts lower than the pads, gear rims); it is kept while the contact stays at least
        `tip_contact` above the finger tips (`tip_shift` <= pad_height / 2 - tip_contact), and
        its score is multiplied by the pad-contact fraction 1 - shift / pad_height.
        Candidates that clear the bench unshifted are unchanged.
      tip_clearance: finger tips keep this height above the bench top in a fingertip grasp.
      tip_contact: least distance from a fingertip grasp's contact to the finger tips.
      chunk: point pairs scored together (memory per step ~ chunk x rotations x points).
    """

    gripper: Any
    num_anchors: int = 256
    partners: int = 2
    rotations: int = 10
    friction: float = 0.3
    max_tilt_deg: float = 60.0
    contact_depth: float = 0.004
    clearance: float = 0.002
    min_contacts: int = 5
    contact_capacity: int = 256
    collisions: bool = True
    open_margin: float = 0.015
    bench_z: float = 0.0
    weights: tuple[float, float] = (0.5, 0.5)
    centroid_sigma: float | None = None
    chunk: int = 16
    fingertip: bool = True
    tip_clearance: float = 0.003
    tip_contact: float = 0.004

    @property
    def cone(self) -> float:
        """Friction-cone half angle atan(mu), radians."""
        return math.atan(self.friction)

    @property
    def max_tilt(self) -> float:
        """`max_tilt_deg` in radians."""
        return math.radians(self.max_tilt_deg)

    def kernel_params(self) -> LocomoParams:
        """These parameters as a plain `LocomoParams` (a subclass's extra fields dropped), the
        static argument the kernels compile for."""
        return LocomoParams(**{f.name: getattr(self, f.name) for f in dataclasses.fields(LocomoParams)})


class Pairs(NamedTuple):
    """Antipodal point pairs: (A, P) indices into the cloud, ok mask and antipodality."""

    first: jax.Array
    second: jax.Array
    ok: jax.Array
    quality: jax.Array


class Grasps(NamedTuple):
    """Every candidate of a scene, (M, R) = (pairs, rotations), in the cloud's frame.

    Attributes:
      centre: (M, R, 3) grasp centre (between the pad centres; a fingertip grasp's lies
        `tip_shift` back along the approach from the contacts' midpoint).
      rotation: (M, R, 3, 3) columns: closing axis x, y = z cross x, approach z.
      width: (M, R) pad-to-pad distance at contact.
      contact: (M, R, 2) C_1, C_2 (eq. 2.8).
      contacts: (M, R, 2) int32 object points under each pad (N_S).
      score: (M, R) R = k prod C_i^w_i (times the centroid weight); 0 where not valid.
      valid: (M, R) candidate passed every test.
      reason: (M, R) int32 first failed test, a `Reject` value (0: passed every test).
      overflow: (M,) a contact neighbourhood held more than `contact_capacity` points (the
        pair's scores may be inexact: grow the capacity).
      neighbourhood: (M,) int32 points in the larger of the pair's two contact neighbourhoods
        (the contact capacity that would have sufficed).
      flags: (M,) int32 `Overflow` code: CONTACTS_FULL where `overflow`.
      tip_shift: (M, R) how far a fingertip grasp is drawn back along its approach, m (0: a
        grasp at the contacts, as LoCoMo places it).
      exact: (property) (M,) bool, no CONTACTS_FULL: the pair's scores are complete.
    """

    centre: jax.Array
    rotation: jax.Array
    width: jax.Array
    contact: jax.Array
    contacts: jax.Array
    score: jax.Array
    valid: jax.Array
    reason: jax.Array
    overflow: jax.Array
    neighbourhood: jax.Array
    flags: jax.Array
    tip_shift: jax.Array

    @property
    def exact(self):
        """(M,) bool: `overflow.is_exact(flags)`, no bit that changes the answer is set (no CELL_CUT,
        CONTACTS_FULL): the pair's scores are those of its whole pad neighbourhoods. `overflow` is wider:
        any capacity exceeded, BALL_OVER included."""
        return is_exact(self.flags)


def anchor_priority(n: int, seed) -> jax.Array:
    """(n,) pseudo-random priorities in (0, 1) from a hash of (index, seed): the same point gets
    the same priority whatever padding follows it, so a batch ranks like one scene alone."""
    idx = jnp.arange(n, dtype=jnp.int32)
    keys = jnp.stack([idx, jnp.broadcast_to(jnp.asarray(seed, jnp.int32), (n,)), idx >> 16], -1)
    return (hash_keys(keys, 1 << 24).astype(jnp.float32) + 0.5) / (1 << 24)


ANCHOR_CHUNK = 8
"""Anchors whose partner searches run together (one matrix product over the cloud)."""


def _top_rows(values, k: int):
    """(indices (C, k) int32, values (C, k)): the k largest of each row, lowest index first among
    ties, as `lax.top_k`, by k row-wise argmax passes (XLA's CPU top_k sorts each row)."""
    idx, val = [], []
    rows = jnp.arange(values.shape[0])
    for _ in range(k):
        i = jnp.argmax(values, axis=1).astype(jnp.int32)
        idx.append(i)
        val.append(values[rows, i])
        values = values.at[rows, i].set(-jnp.inf)
    return jnp.stack(idx, 1), jnp.stack(val, 1)


PAIRABLE_SLACK = 1e-3
"""rad added to `pairable`'s limit: the float32 cone test errs by ~1e-4 and the tilt test allows
1e-6, so a pair at the boundary is not lost to rounding."""


def pairable(normals, params: LocomoParams) -> jax.Array:
    """(N,) bool: normals whose elevation above the horizontal is at most max_tilt + cone (plus
    `PAIRABLE_SLACK`). No other point can make a feasible pair with a steeper one: a pair's chord
    lies within the cone of its normal, and an approach perpendicular to a chord at elevation e
    tilts at least e from straight down, which the tilt test refuses past max_tilt. In a scene seen from above
    (parts' tops, a pile) most points are such: drawing anchors among them wasted the draws."""
    limit = params.max_tilt + params.cone + PAIRABLE_SLACK
    if limit >= math.pi / 2:
        return jnp.ones(normals.shape[0], bool)
    return jnp.abs(normals[:, 2]) <= jnp.float32(math.sin(limit))


@float32_kernel
def antipodal_pairs(points, normals, valid, seed, params: LocomoParams) -> Pairs:
    """Anchors drawn by `seed` among valid points with a normal that can pair (`pairable`); for
    each, the `partners` most antipodal points whose distance fits [min_width, stroke]."""
    points, normals, valid = jnp.asarray(points), jnp.asarray(normals), jnp.asarray(valid)
    n = points.shape[0]
    g = params.gripper
    has_normal = valid & (jnp.sum(normals * normals, axis=1) > 0.5)
    prio = jnp.where(has_normal & pairable(normals, params), anchor_priority(n, seed), -1.0)
    a = min(params.num_anchors, n)
    prio_a, anchor = jax.lax.top_k(prio, a)
    cos_cone = jnp.cos(jnp.float32(params.cone))
    k = min(params.partners, n)

    # Coordinates about the cloud's mean (small values: the products below lose little), and
    # per anchor chunk the dot products with every point by one (N, 3) x (3, 3C) product.
    use = valid[:, None]
    mean = jnp.sum(jnp.where(use, points, 0.0), 0) / jnp.maximum(jnp.sum(valid), 1)
    rel = jnp.where(use, points - mean, 0.0)
    sq = jnp.sum(rel * rel, axis=1)
    own = jnp.sum(rel * normals, axis=1)  # p_j . n_j
    min_w = max(g.min_width, 1e-6)

    def partners(ids):  # (C,) anchors
        pa, na = rel[ids], normals[ids]
        c = ids.shape[0]
        prod = rel @ jnp.concatenate([pa, na], 0).T  # (N, 2C): p_j . p_a, p_j . n_a
        n_dot_pa = normals @ pa.T  # (N, C): n_j . p_a
        d2 = sq[:, None] - 2.0 * prod[:, :c] + jnp.sum(pa * pa, 1)[None]
        dist = jnp.sqrt(jnp.maximum(d2, 0.0))
        inv = 1.0 / jnp.maximum(dist, 1e-12)
        c1 = jnp.abs(prod[:, c:] - jnp.sum(pa * na, 1)[None]) * inv  # |(p_j - p_a) . n_a| / d
        c2 = jnp.abs(own[:, None] - n_dot_pa) * inv  # |(p_j - p_a) . n_j| / d
        ok = has_normal[:, None] & (dist >= min_w) & (dist <= g.stroke)
        ok = ok & (c1 >= cos_cone) & (c2 >= cos_cone)
        return _top_rows(jnp.where(ok, jnp.minimum(c1, c2), -1.0).T, k)

    second, quality = map_chunks(partners, (anchor,), min(ANCHOR_CHUNK, a))
    ok = (prio_a >= 0)[:, None] & (quality >= 0)
    first = jnp.broadcast_to(anchor[:, None].astype(jnp.int32), second.shape)
    return Pairs(first, second, ok, quality)


def _pair_frames(p1, p2, rotations: int, max_tilt: float):
    """Per pair: centre, closing axis a, width, and per rotation the approach z and y axes."""
    d = p2 - p1
    width = jnp.sqrt(jnp.sum(d * d, axis=-1))
    a = d / jnp.maximum(width, 1e-12)[..., None]
    centre = 0.5 * (p1 + p2)
    down = jnp.array([0.0, 0.0, -1.0], jnp.float32)
    b0 = down - (a @ down)[..., None] * a
    nb = jnp.sqrt(jnp.sum(b0 * b0, axis=-1))
    # A vertical chord has no downward approach: take any perpendicular (its tilt rejects it).
    alt = jnp.cross(a, jnp.array([1.0, 0.0, 0.0], jnp.float32))
    alt = jnp.where(
        (jnp.sum(alt * alt, -1) > 1e-6)[..., None], alt, jnp.cross(a, jnp.array([0.0, 1.0, 0.0], jnp.float32))
    )
    alt = alt / jnp.sqrt(jnp.sum(alt * alt, axis=-1, keepdims=True))
    b0 = jnp.where((nb > 1e-6)[..., None], b0 / jnp.maximum(nb, 1e-12)[..., None], alt)
    e2 = jnp.cross(a, b0)
    if rotations == 1:
        theta = jnp.zeros((1,), jnp.float32)
    else:
        theta = jnp.linspace(-max_tilt, max_tilt, rotations, dtype=jnp.float32)
    cos, sin = jnp.cos(theta), jnp.sin(theta)
    return centre, a, width, b0, e2, cos, sin


def first_failure(ok0, tilt, bench, collide, few):
    """(C, R) int32 `Grasps.reason`: the first failed test (`Reject`), OK where all pass."""
    r = Reject
    return jnp.where(~ok0[:, None], r.NO_PAIR, jnp.where(tilt, r.TILT, jnp.where(bench, r.BENCH, jnp.where(
        collide, r.COLLISION, jnp.where(few, r.FEW_CONTACTS, r.OK))))).astype(jnp.int32)


@float32_kernel
def contact_neighbourhoods(points, valid, pairs: Pairs, params: LocomoParams, cap: int, chunk: int):
    """For each pair, the cloud points within `pad_reach` of each pad centre (the pair's two
    points), compacted to `cap` indices (n: none): (idx1 (M, cap), size1 (M,), idx2, size2).
    The first pad's neighbourhood is its anchor's, found once per anchor (all partners of an
    anchor share it), the second pad's once per pair."""
    n = points.shape[0]
    r_pad = pad_reach(params)
    pts = jnp.where(valid[:, None], points, jnp.inf)

    def near(p):  # (C, 3)
        inside = jnp.sum((pts[None] - p[:, None]) ** 2, -1) <= r_pad * r_pad  # (C, N)
        idx = jax.vmap(lambda mm: jnp.nonzero(mm, size=cap, fill_value=n)[0])(inside)
        return idx, jnp.sum(inside, axis=1, dtype=jnp.int32)

    def far(p):  # what `near` gives a row that is skipped: nothing near
        return jnp.full((p.shape[0], cap), n, jnp.int32), jnp.zeros((p.shape[0],), jnp.int32)

    partners = pairs.first.shape[1]
    idx_a, size_a = map_valid_first(
        near, far, (points[pairs.first[:, 0]],), jnp.any(pairs.ok, axis=1), chunk
    )
    idx2, size2 = map_valid_first(
        near, far, (points[pairs.second.reshape(-1)],), pairs.ok.reshape(-1), chunk
    )
    return jnp.repeat(idx_a, partners, axis=0), jnp.repeat(size_a, partners, axis=0), idx2, size2


class SceneInputs(NamedTuple):
    """What every chunk of `score_grasps` reads: the padded cloud (a last +inf row: no point),
    its ZMS, the collision cloud, the centroid, the pads' ZMS, the rotations and Sigma^-1."""

    points: jax.Array
    shift: jax.Array
    collision: jax.Array
    centroid: jax.Array
    pad_shift: jax.Array
    cos: jax.Array
    sin: jax.Array
    sigma_inv: jax.Array


@float32_kernel
def score_chunk(scene: SceneInputs, params: LocomoParams, cap: int, c, ax, w, u0, u1, ok0, idx1, size1,
                idx2, size2):
    """Every test and the score of a chunk of C pairs x R rotations (`score_grasps`'s stages);
    idx / size: the pads' gathered neighbourhoods (`contact_neighbourhoods`)."""
    f = PairFrames(c, ax, w, u0, u1)
    cos, sin = scene.cos, scene.sin
    zax = cos[None, :, None] * u0[:, None] + sin[None, :, None] * u1[:, None]  # (C, R, 3)
    yax = sin[None, :, None] * u0[:, None] - cos[None, :, None] * u1[:, None]
    bench, tilt = bench_and_tilt(f, yax, zax, params)
    back, lifted = tip_shift(lowest_point(f, yax, zax, params), zax, params)
    bench = bench & ~lifted
    if params.collisions:
        collide = swept_collisions(scene.collision, f, cos, sin, params, back)
    else:
        collide = jnp.zeros((c.shape[0], cos.shape[0]), bool)
    c1, n1, c2, n2 = (v for finger, idx in enumerate((idx1, idx2)) for v in pad_contact_scores(
        scene.points[idx] - c[:, None], scene.shift[idx], f, yax, zax, cos, sin, scene.pad_shift, finger,
        scene.sigma_inv, params, back))
    few = (n1 < params.min_contacts) | (n2 < params.min_contacts)
    reason = first_failure(ok0, tilt, bench, collide, few)
    score = jnp.power(c1, params.weights[0]) * jnp.power(c2, params.weights[1])
    score = score * (1.0 - back / params.gripper.pad_height)  # the pads' contact fraction
    if params.centroid_sigma is not None:
        near = jnp.exp(-0.5 * jnp.sum((c - scene.centroid) ** 2, -1) / params.centroid_sigma**2)
        score = score * near[:, None]
    score = jnp.where(reason == 0, score, 0.0)
    rot = jnp.stack([jnp.broadcast_to(ax[:, None], yax.shape), yax, zax], axis=-1)
    centre = c[:, None] - back[..., None] * zax
    return (rot, jnp.stack([c1, c2], -1), jnp.stack([n1, n2], -1), score, reason == 0, reason,
            (size1 > cap) | (size2 > cap), jnp.maximum(size1, size2), centre, back)


def skipped_chunk(rotations: int, c: int):
    """What `score_chunk` gives a chunk of C pairs without a partner (NO_PAIR, nothing else)."""
    zf, zi = jnp.zeros((c, rotations), jnp.float32), jnp.zeros((c, rotations), jnp.int32)
    return (jnp.zeros((c, rotations, 3, 3), jnp.float32), jnp.zeros((c, rotations, 2), jnp.float32),
            jnp.zeros((c, rotations, 2), jnp.int32), zf, zf > 0, zi + int(Reject.NO_PAIR),
            jnp.zeros((c,), bool), jnp.zeros((c,), jnp.int32), jnp.zeros((c, rotations, 3), jnp.float32), zf)


@float32_kernel
def score_grasps(points, shift, valid, collision, collision_valid, pad_shift, pairs: Pairs,
                 params: LocomoParams, sigma_inv) -> Grasps:
    """Score every (pair, rotation) candidate of one scene.

    Stages per chunk of pairs (`score_chunk`): frames, swept-box collisions
    (`swept_collisions`, if `params.collisions`), bench and tilt (`bench_and_tilt`), contact
    scores per pad (`pad_contact_scores` over `contact_neighbourhoods`), first failed test,
    R (eq. 2.9). Chunks without a valid pair are skipped.

    Args:
      points: (N, 3) cloud; shift: (N, 3) its ZMS n_rho; valid: (N,) bool.
      collision: (Nc, 3) points the gripper must not meet (usually the cloud), with
        collision_valid (Nc,).
      pad_shift: (2, ny, nz, 3) each pad's ZMS in the gripper frame (`jaxzms.sim.gripper_specs.pad_zms`).
      pairs: from `antipodal_pairs`.
      sigma_inv: (3, 3) inverse covariance Sigma^-1 of eq. 2.5.
    """
    n = points.shape[0]
    first, second, pair_ok = pairs.first.reshape(-1), pairs.second.reshape(-1), pairs.ok.reshape(-1)
    m, r = first.shape[0], params.rotations
    centre, a, width, b0, e2, cos, sin = _pair_frames(points[first], points[second], r, params.max_tilt)
    cap = min(params.contact_capacity, n)
    chunk = max(1, min(params.chunk, m))
    scene = SceneInputs(
        points=jnp.concatenate([jnp.where(valid[:, None], points, jnp.inf), jnp.full((1, 3), jnp.inf)]),
        shift=jnp.concatenate([shift, jnp.zeros((1, 3), shift.dtype)]),
        collision=jnp.where(collision_valid[:, None], collision, jnp.inf),
        centroid=jnp.sum(jnp.where(valid[:, None], points, 0.0), 0) / jnp.maximum(jnp.sum(valid), 1),
        pad_shift=jnp.asarray(pad_shift, jnp.float32), cos=cos, sin=sin, sigma_inv=sigma_inv)
    hoods = contact_neighbourhoods(points, valid, pairs, params, cap, chunk)
    rot, contact, contacts, score, good, reason, over, size, cen, back = map_valid_first(
        lambda *xs: score_chunk(scene, params, cap, *xs), lambda *xs: skipped_chunk(r, xs[0].shape[0]),
        (centre, a, width, b0, e2, pair_ok, *hoods), pair_ok, chunk)
    over = over & pair_ok
    skipped = ~pair_ok[:, None, None]  # a skipped chunk's centres are zeros: the pair's midpoint
    return Grasps(
        centre=jnp.where(skipped, centre[:, None], cen), rotation=rot,
        width=jnp.broadcast_to(width[:, None], (m, r)), contact=contact, contacts=contacts, score=score,
        valid=good, reason=reason, overflow=over, neighbourhood=jnp.where(pair_ok, size, 0),
        flags=flag(over, Overflow.CONTACTS_FULL), tip_shift=back)


@float32_kernel
def rank_scene(
    points,
    shift,
    normals,
    valid,
    pad_shift,
    seed,
    params: LocomoParams,
    sigma_inv,
    collision=None,
    collision_valid=None,
) -> Grasps:
    """Candidates and scores of one scene (the cloud is its own collision cloud by default).
    Pure and fixed-shape: jit it, vmap it over scenes."""
    if collision is None:
        collision, collision_valid = points, valid
    pairs = antipodal_pairs(points, normals, valid, seed, params)
    return score_grasps(points, shift, valid, collision, collision_valid, pad_shift, pairs, params, sigma_inv)


__all__ = [
    "ANCHOR_CHUNK", "Grasps", "LocomoParams", "PairFrames", "Pairs", "SceneInputs", "anchor_priority",
    "PAIRABLE_SLACK", "antipodal_pairs", "pairable", "bench_and_tilt", "candidate_collisions",
    "contact_neighbourhoods",
    "first_failure", "lowest_point", "pad_contact_scores", "pad_reach", "pose_scores", "rank_scene",
    "soft_window",
    "score_chunk", "score_grasps", "skipped_chunk", "swept_collisions", "tip_shift"
]
