"""LoCoMo's antipodal pairs: the first grasp type.

Anchors drawn from a seed, their most antipodal partners within the friction cone and the
stroke, `rotations` approaches about each chord; tilt, bench, few-contacts (and, exhaustive,
collision) tested and LoCoMo's R scored in the same kernel pass (`kernels.locomo.rank_scene`:
the contact neighbourhoods that score a pad also count its points). The contact capacity is
chosen and grown here, outside jit, so no score is silently truncated.
"""

from __future__ import annotations

import functools
import time

import jax
import numpy as np

from jaxzms.cloud.capacity import Capacities, RunOutcome, run_growing
from jaxzms.grasping.config import GraspConfig
from jaxzms.grasping.protocol import Candidates, GraspType, SensedScene
from jaxzms.kernels import locomo
from jaxzms.kernels.overflow import reduce_flags
from jaxzms.sim.gripper_specs import pad_zms


@functools.cache
def _jitted_rank(params: locomo.LocomoParams, batched: bool):
    def one(points, shift, normals, valid, pad_shift, seed, sigma_inv):
        return locomo.rank_scene(points, shift, normals, valid, pad_shift, seed, params, sigma_inv)

    fn = jax.vmap(one, in_axes=(0, 0, 0, 0, None, None, None)) if batched else one
    return jax.jit(fn)


def _sigma_inv(config: GraspConfig) -> np.ndarray:
    return np.eye(3, dtype=np.float32) / np.float32(config.sigma_m ** 2)


_CAPACITY: dict = {}
"""Last contact capacity that sufficed, by (config, shape): the next call starts there."""


def run_rank(clouds, shift, normal, valid, config: GraspConfig, batched: bool, collisions: bool):
    """(Grasps, seconds, kernel params): candidates and scores; if a contact neighbourhood
    overflowed, rerun with a capacity that fits the largest (the kernel reports their sizes)."""
    pads = pad_zms(config.gripper, config.radius)
    n = clouds.shape[-2]
    memo = (config, clouds.shape)

    def attempt(caps: Capacities) -> RunOutcome:
        params = config.params(caps.contact_capacity, collisions)
        t0 = time.perf_counter()
        out = jax.block_until_ready(_jitted_rank(params, batched)(
            clouds, shift, normal, valid, pads, np.int32(config.seed), _sigma_inv(config)))
        elapsed = time.perf_counter() - t0
        out = jax.device_get(out)
        need = int(out.neighbourhood.max(initial=0))
        return RunOutcome((out, elapsed, params), int(reduce_flags(out.flags)), {"contact_capacity": need})

    first = Capacities(contact_capacity=_CAPACITY.get(memo, min(n, config.contact_capacity)))
    out, info = run_growing(attempt, first, limits={"contact_capacity": n}, what="LoCoMo ranking")
    _CAPACITY[memo] = info.capacities.contact_capacity
    return out


def flat(g: locomo.Grasps, **kw) -> Candidates:
    """One scene's kernel `Grasps` (M, R) as flat `Candidates`."""
    return Candidates(
        centre=g.centre.reshape(-1, 3), rotation=g.rotation.reshape(-1, 3, 3), width=g.width.reshape(-1),
        score=g.score.reshape(-1), valid=g.valid.reshape(-1), reason=g.reason.reshape(-1),
        contact=g.contact.reshape(-1, 2), contacts=g.contacts.reshape(-1, 2), pose_tested=True,
        tip_shift=g.tip_shift.reshape(-1), **kw)


def generate(scene: SensedScene, config: GraspConfig, exhaustive: bool = False) -> Candidates:
    """Every (pair, rotation) candidate of one sensed scene, scored by LoCoMo; collisions tested
    in the kernel only when `exhaustive` (else lazily by `feasibility`, best first)."""
    g, rank_s, params = run_rank(scene.cloud, scene.shift, scene.normals, scene.valid, config,
                                 batched=False, collisions=exhaustive)
    return flat(g, collision_tested=exhaustive, rank_s=rank_s, extra=params)


FINE = {"voxel_size": 0.002, "radius": 0.008, "normal_radius": 0.006, "num_anchors": 1024}
"""The settings the planner retries where the given ones find no feasible grasp: a 10 mm thin
part at a 4 mm leaf has too few points and its 10 mm normal balls span its faces (on the tune
split's nine parts under 5 cm this took one part from 0 feasible grasps to 5 and left the others
with grasps)."""

GRASP_TYPE = GraspType(
    name="antipodal", generate=generate, retries=(("fine", FINE),), fallbacks=("pinch",), refinable=True,
    description="LoCoMo antipodal pad pairs within the friction cone (thesis 2.5-2.6), scored by R; "
                "retried at a finer leaf, then pinches, where none is feasible")


__all__ = [
    "GRASP_TYPE", "flat", "generate", "run_rank"
]
