"""Grasp refinement by gradient: ranked grasps moved up LoCoMo's score on the sensed cloud.

LoCoMo's R (eq. 2.9) with hard pad windows has no gradient with respect to the pose for flat
pads (`kernels.locomo.pose_scores`). With soft windows (`softness` > 0) it does: each cloud
point weighs how far inside a pad's window it lies, so the score moves smoothly as the pose
moves, and `jax.grad` says where the contacts improve. `refine_grasps` takes a `GraspSet`,
steps each pose's centre and orientation up the soft score (normalised steps, a trust region
of `max_shift` and `max_turn`), puts every pose of the path through the shared feasibility
tests (tilt, bench, swept volume against the cloud and the unknown space), and returns per
grasp the feasible pose of the best *hard* score on its path; where none beats the start, the
original.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxzms.grasping import feasibility, registry
from jaxzms.grasping.config import GraspConfig
from jaxzms.grasping.protocol import Candidates, GraspSet, Reranker, take
from jaxzms.grasping.sensing import features
from jaxzms.kernels import locomo
from jaxzms.kernels.locomo import Reject
from jaxzms.sim.gripper_specs import pad_zms


@dataclasses.dataclass(frozen=True)
class RefineConfig:
    """How `refine_grasps` moves poses.

    Attributes:
      steps: gradient steps per grasp.
      step_m: length of each centre step (along the normalised gradient), m.
      step_rad: angle of each rotation step (about the normalised rotation gradient), rad.
      max_shift: the centre stays within this of where it started, m.
      max_turn: the orientation stays within this angle of where it started, rad.
      softness: the soft pad windows' length scale, m (`kernels.locomo.soft_window`).
    """

    steps: int = 30
    step_m: float = 0.0005
    step_rad: float = 0.01
    max_shift: float = 0.006
    max_turn: float = 0.15
    softness: float = 0.0005

    def __post_init__(self):
        if self.steps < 0:
            raise ValueError(f"RefineConfig.steps must be >= 0, got {self.steps!r}")
        for f in ("step_m", "step_rad", "max_shift", "max_turn", "softness"):
            if not getattr(self, f) > 0:
                raise ValueError(f"RefineConfig.{f} must be > 0, got {getattr(self, f)!r}")


class Refinement(NamedTuple):
    """What `refine_grasps` did, per grasp of the input (K,).

    Attributes:
      score_before, score_after: hard LoCoMo R at the input and the returned pose.
      moved_m: centre displacement; turned_rad: rotation angle between the two poses.
      refined: True where the returned pose is a refined one (False: the original was kept).
      rejected: why the original was kept: '' (refined), 'no_gain' (no pose on the path beat
        the start by `MIN_GAIN`), 'not_refinable' (a pinch or a fingertip grasp), or the failed
        feasibility test (`Reject` label) of the best-scoring path pose that did beat it;
        for arm-tested grasps (`GraspSet.joints`) the moved pose is tested by the arm again,
        and kept back with "reach" / "arm_bench" / "arm_collision" where it fails.
    """

    score_before: np.ndarray
    score_after: np.ndarray
    moved_m: np.ndarray
    turned_rad: np.ndarray
    refined: np.ndarray
    rejected: np.ndarray


def _rodrigues(w):
    """(K, 3, 3) rotation matrices exp([w]x) of (K, 3) rotation vectors (smooth at 0)."""
    t2 = jnp.sum(w * w, -1)[:, None, None]
    t = jnp.sqrt(t2 + 1e-30)
    small = t2 < 1e-12
    a = jnp.where(small, 1.0 - t2 / 6, jnp.sin(t) / t)
    b = jnp.where(small, 0.5 - t2 / 24, (1 - jnp.cos(t)) / jnp.where(small, 1.0, t2))
    x, y, z = w[:, 0], w[:, 1], w[:, 2]
    zero = jnp.zeros_like(x)
    k = jnp.stack([jnp.stack([zero, -z, y], -1), jnp.stack([z, zero, -x], -1),
                   jnp.stack([-y, x, zero], -1)], -2)
    return jnp.eye(3) + a * k + b * (k @ k)


GRAD_FLOOR = 1e-6
"""A gradient norm (score per metre or per radian) below this is no direction: no step."""
MIN_GAIN = 1e-4
"""A refined pose must beat the start's hard R by this much (not float noise)."""


@functools.cache
def _ascent(params: locomo.LocomoParams, cfg: RefineConfig):
    def scores(points, shift, valid, centre, rotation, width, pads, sigma_inv, softness):
        """(R (K,), C_1 C_2 (K, 2), points under each pad (K, 2))."""
        return locomo.pose_scores(points, shift, valid, centre, rotation, width, pads, sigma_inv, params,
                                  softness=softness)

    def soft_total(dw, points, shift, valid, c0, r0, width, pads, sigma_inv):
        d, w = dw
        return jnp.sum(scores(points, shift, valid, c0 + d, r0 @ _rodrigues(w), width, pads, sigma_inv,
                              cfg.softness)[0])

    grad = jax.grad(soft_total)

    def run(points, shift, valid, c0, r0, width, pads, sigma_inv):
        k = c0.shape[0]
        hard0 = scores(points, shift, valid, c0, r0, width, pads, sigma_inv, 0.0)[0]

        def step(carry, _):
            d, w = carry
            gd, gw = grad((d, w), points, shift, valid, c0, r0, width, pads, sigma_inv)
            nd = jnp.linalg.norm(gd, axis=-1, keepdims=True)
            nw = jnp.linalg.norm(gw, axis=-1, keepdims=True)
            d = d + cfg.step_m * gd / jnp.maximum(nd, 1e-20) * (nd > GRAD_FLOOR)
            w = w + cfg.step_rad * gw / jnp.maximum(nw, 1e-20) * (nw > GRAD_FLOOR)
            dn = jnp.linalg.norm(d, axis=-1, keepdims=True)
            d = d * jnp.minimum(1.0, cfg.max_shift / jnp.maximum(dn, 1e-20))
            wn = jnp.linalg.norm(w, axis=-1, keepdims=True)
            w = w * jnp.minimum(1.0, cfg.max_turn / jnp.maximum(wn, 1e-20))
            c, r = c0 + d, r0 @ _rodrigues(w)
            return (d, w), (c, r, *scores(points, shift, valid, c, r, width, pads, sigma_inv, 0.0))

        zeros = jnp.zeros((k, 3), jnp.float32)
        _, path = jax.lax.scan(step, (zeros, zeros), None, length=cfg.steps)
        return hard0, *path  # (K,); per step (S, K, ...): centre, rotation, R, C_1 C_2, contacts

    return jax.jit(run)


def refine_grasps(grasps: GraspSet, config: GraspConfig = GraspConfig(),
                  refine: RefineConfig = RefineConfig(), *, obstacles=None) -> tuple[GraspSet, Refinement]:
    """Move each grasp of `grasps` up LoCoMo's soft-window score on the cloud it was ranked on
    (`grasps.cloud`, with the ZMS at `config.radius`), then test the moved poses.

    Args:
      grasps: ranked grasps (`rank_grasps`), any grasp type whose width is pad to pad.
      config: the ranking's config (gripper, radius, sigma, contact depth, clearance, weights;
        for a type that configures its own, as `rim` does, that type's `configure(config)`).
      refine: steps, step sizes, trust region and softness.
      obstacles: (K, 3) unknown-space voxel centres (`grasping.unknown_space`) the moved
        fingers must stay clear of, as in ranking; None: the cloud only.

    Returns:
      (the grasps at their refined poses where refinement helped and the pose passed every
      test, `score`, `contact` and `contacts` LoCoMo's hard R and its terms there (unchanged
      elsewhere), in the input's order: no longer sorted by score; `Refinement`, per grasp).
      Only pad-contact grasps without fingertip draw-back are moved (`GraspType.refinable`).
    """
    k = len(grasps.score)
    cloud = np.asarray(grasps.cloud, np.float32)
    if k == 0 or not len(cloud):
        empty = np.zeros(k)
        return grasps, Refinement(empty, empty, empty, empty, np.zeros(k, bool), np.full(k, "", object))
    valid = np.ones(len(cloud), bool)
    shift = np.asarray(features(cloud, valid, config, batched=False)[0], np.float32)
    params = config.params(contact_capacity=max(1, len(cloud)), collisions=True)
    pads = np.asarray(pad_zms(config.gripper, config.radius), np.float32)
    sigma_inv = np.eye(3, dtype=np.float32) / np.float32(config.sigma_m ** 2)
    c0 = np.asarray(grasps.position, np.float32)
    r0 = np.asarray(grasps.rotation, np.float32)
    width = np.asarray(grasps.width, np.float32)
    before, path_c, path_r, path_score, path_contact, path_contacts = (
        np.asarray(a) for a in _ascent(params, refine)(cloud, shift, valid, c0, r0, width, pads, sigma_inv))
    before = before.astype(np.float32)
    s_steps = path_score.shape[0]
    flat_c, flat_r = path_c.reshape(-1, 3), path_r.reshape(-1, 3, 3)  # row s * K + k: step s, grasp k
    flat_w = np.tile(width, s_steps)
    n = len(flat_c)
    cand = Candidates(centre=flat_c, rotation=flat_r, width=flat_w, score=path_score.reshape(-1),
                      valid=np.ones(n, bool), reason=np.zeros(n, np.int32),
                      contact=np.zeros((n, 2), np.float32), contacts=np.zeros((n, 2), np.int32),
                      pose_tested=False)
    cand = feasibility.pose_tests(cand, params)
    reason = np.asarray(cand.reason).copy()
    movable = _refinable(grasps)
    gain = path_score > (before + MIN_GAIN)[None] if s_steps else np.zeros((0, k), bool)  # (S, K)
    gain &= movable[None]
    test = (reason == Reject.OK) & gain.reshape(-1)
    if test.any():  # only the steps that could win are swept through the cloud
        reason[test] = feasibility.collider(cand, cloud, valid, params, obstacles)(np.flatnonzero(test))
    reason = reason.reshape(s_steps, k)
    feasible_score = np.where((reason == Reject.OK) & gain, path_score, -np.inf)
    cols = np.arange(k)
    pick = np.argmax(feasible_score, axis=0) if s_steps else np.zeros(k, int)
    use = np.isfinite(feasible_score[pick, cols]) if s_steps else np.zeros(k, bool)
    pos, rot = c0.copy(), r0.copy()
    if use.any():
        pos[use], rot[use] = path_c[pick, cols][use], path_r[pick, cols][use]
    joints, arm_why = _arm_retest(grasps, pos, rot, use, config, obstacles)
    pos[arm_why != ""], rot[arm_why != ""] = c0[arm_why != ""], r0[arm_why != ""]
    use &= arm_why == ""
    after = np.where(use, path_score[pick, cols], before) if s_steps else before
    why = np.full(k, "no_gain", object)
    why[~movable] = "not_refinable"
    why[use] = ""
    if s_steps:  # the best-scoring gain that failed a test says why it was not taken
        failed = np.where(gain & (reason != Reject.OK), path_score, -np.inf)
        best_failed = np.argmax(failed, axis=0)
        for j in np.flatnonzero(~use & np.isfinite(failed[best_failed, cols])):
            why[j] = Reject(int(reason[best_failed[j], j])).label
    why[arm_why != ""] = arm_why[arm_why != ""]  # the best gain failed the arm test: kept as it was
    turned = np.arccos(np.clip((np.einsum("kij,kij->k", rot, r0) - 1) / 2, -1, 1))
    score = np.where(use, after, np.asarray(grasps.score))
    contact, contacts = np.asarray(grasps.contact).copy(), np.asarray(grasps.contacts).copy()
    if use.any():
        contact[use], contacts[use] = path_contact[pick, cols][use], path_contacts[pick, cols][use]
    out = dataclasses.replace(grasps, position=pos, rotation=rot, score=score, contact=contact,
                              contacts=contacts, joints=joints)
    return out, Refinement(before, after, np.linalg.norm(pos - c0, axis=1), turned, use, why)


def _arm_retest(grasps: GraspSet, pos, rot, use, config: GraspConfig, obstacles):
    """((K, 3, 6) joints or None, (K,) str): where the grasps were arm-tested (`joints` set), the
    moved ones (`use`) tested again at their new pose with the trials' default motion; a reason
    ("reach", "arm_bench", "arm_collision") where a moved pose fails (it is moved back), "" else."""
    why = np.full(len(use), "", object)
    if grasps.joints is None or not use.any():
        return grasps.joints, why
    from jaxzms.sim import kinematics
    from jaxzms.sim.trial_world import TrialConfig

    moved = np.flatnonzero(use)
    check = kinematics.grasp_motion(pos[moved], rot[moved], TrialConfig(gripper=config.gripper),
                                    obstacles=feasibility.arm_obstacles(grasps.cloud, obstacles))
    joints = np.asarray(grasps.joints).copy()
    ok = moved[check.ok]
    joints[ok] = check.joints[check.ok][:, list(kinematics.RECORDED_WAYPOINTS)]
    why[moved[~check.ok]] = check.reason[~check.ok]
    return joints, why


def _refinable(grasps: GraspSet) -> np.ndarray:
    """(K,) grasps whose score is LoCoMo's R of the pose alone: pad-contact types (not pinches,
    whose score is not R) with no fingertip draw-back (whose ranking score carries a factor R
    of the pose does not)."""
    k = len(grasps.score)
    kinds = np.asarray(grasps.type if grasps.type is not None else ["antipodal"] * k, str)
    shift = np.zeros(k) if grasps.tip_shift is None else np.asarray(grasps.tip_shift, float)
    refinable = [n for n in set(kinds) if registry.grasp_type(n).refinable]
    return np.isin(kinds, refinable) & (shift == 0)


def rerank(grasps: GraspSet, scene, config: GraspConfig) -> tuple[GraspSet, dict]:
    """The reranker: every grasp refined (`refine_grasps`, clear of the unknown space), then
    ordered by its refined score (ties keep the order before); info: grasps moved, mean gain."""
    refine = scene.context.setting("refine", RefineConfig())
    kind = registry.grasp_type(str(grasps.type[0])) if len(grasps.score) else None
    cfg = kind.configure(config) if kind is not None else config
    moved, rep = refine_grasps(grasps, cfg, refine, obstacles=scene.unknown if len(scene.unknown) else None)
    order = np.argsort(-np.asarray(moved.score), kind="stable")
    gain = float(np.mean(rep.score_after - rep.score_before)) if len(order) else 0.0
    return take(moved, order), {"refined": int(rep.refined.sum()), "refine_gain": gain}


RERANKER = Reranker(name="refine", rerank=rerank,
                    description="each grasp moved up LoCoMo's soft-window score by gradient ascent (balls "
                                "held fixed), retested, then ordered by its refined score")


__all__ = [
    "GRAD_FLOOR", "MIN_GAIN", "RERANKER", "RefineConfig", "Refinement", "refine_grasps", "rerank"
]
