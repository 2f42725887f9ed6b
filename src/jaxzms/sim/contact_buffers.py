"""MuJoCo Warp's fixed contact and constraint buffers, checked after every call and grown.

MJX impl "warp" allocates `naconmax` contacts for all worlds of a call and `njmax` constraint
rows per world; a step that finds more drops the rest, which this project measured changing
trial outcomes. Like the kernels' `Overflow` bits, the counts are read after every call
(`warp_counts`, traced: the largest over the call's steps), compared with the sizes
(`needs`), and the caller grows the buffer and reruns (`run_with_buffers`): an overflow is
never passed on. Impl "jax" has no such buffers (its counts are zeros).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from jaxzms.cloud.capacity import CapacityError

MAX_GROWTHS = 6
"""Buffer doublings tried before giving up (64x the first size)."""


class Buffers(NamedTuple):
    """Warp buffer sizes: contacts per world (`naconmax` = worlds x this) and constraint rows
    per world (`njmax`)."""

    contacts_per_world: int
    rows_per_world: int

    def sizes(self, nworld: int) -> dict:
        """make_data's keyword arguments for `nworld` worlds."""
        return {"naconmax": nworld * self.contacts_per_world, "njmax": self.rows_per_world}


def warp_counts(d):
    """(2,) int32 of a traced MJX data: contacts MuJoCo Warp found in the step (all worlds)
    and constraint rows of this world; zeros for impl "jax"."""
    import jax.numpy as jnp

    impl = getattr(d, "_impl", None)
    nacon, nefc = getattr(impl, "nacon", None), getattr(impl, "nefc", None)
    if nacon is None or nefc is None:
        return jnp.zeros(2, jnp.int32)
    return jnp.stack([jnp.max(nacon), jnp.max(nefc)]).astype(jnp.int32)


def needs(counts, buffers: Buffers, nworld: int) -> Buffers | None:
    """The buffers a call needed, or None where it fit: `counts` (..., 2) are `warp_counts`
    of every step and world of the call (contacts of all worlds, rows of one world)."""
    c = np.asarray(counts).reshape(-1, 2)
    if not len(c):
        return None
    nacon, nefc = int(c[:, 0].max()), int(c[:, 1].max())
    over_contacts = nacon > nworld * buffers.contacts_per_world
    over_rows = nefc > buffers.rows_per_world
    if not (over_contacts or over_rows):
        return None
    per_world = -(-nacon // max(nworld, 1))
    have = buffers
    return Buffers(max(per_world, have.contacts_per_world) if over_contacts else have.contacts_per_world,
                   max(nefc, have.rows_per_world) if over_rows else have.rows_per_world)


def grown(buffers: Buffers, need: Buffers) -> Buffers:
    """At least double the buffer that overflowed, and at least what the call needed."""
    def grow(have, want):
        return have if want <= have else max(2 * have, want)

    return Buffers(grow(buffers.contacts_per_world, need.contacts_per_world),
                   grow(buffers.rows_per_world, need.rows_per_world))


def run_with_buffers(call: Callable[[Buffers], tuple], first: Buffers, nworld: int, *, what: str):
    """`call(buffers) -> (result, counts)` rerun with grown buffers until nothing overflowed;
    returns (result, the buffers that sufficed). Raises CapacityError after MAX_GROWTHS."""
    buffers = first
    for _ in range(MAX_GROWTHS + 1):
        result, counts = call(buffers)
        need = needs(counts, buffers, nworld)
        if need is None:
            return result, buffers
        buffers = grown(buffers, need)
    raise CapacityError(f"{what}: MuJoCo Warp's contact buffers still overflowed at {buffers} after "
                        f"{MAX_GROWTHS} growths")


__all__ = ["Buffers", "MAX_GROWTHS", "grown", "needs", "run_with_buffers", "warp_counts"]
