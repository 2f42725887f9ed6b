"""Exact open-addressing hash tables over integer keys, built with scatter-min.

Both the voxel grid and the ZMS cell grid group points by an integer key (a voxel or cell
index). A comparison sort does that too, but XLA's CPU sort costs about 0.35 s per million
keys; a hash table costs a few scatter/gather passes. The table here never merges two
different keys: a slot belongs to the first point that claims it (lowest index, so the result
is deterministic), and every other point compares its full key with the owner's before it
joins that slot; points that find a foreign key walk on (linear probing).

The table has `table_size` slots, a power of two at least twice the number of inserted keys,
so the probe chains stay short and always end at a free slot.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

EMPTY = jnp.iinfo(jnp.int32).max
"""Owner value of a free slot."""

# Large odd multipliers (Teschner et al. 2003 spatial hashing; the last one from Murmur).
PRIMES = (73856093, 19349663, 83492791)
MIX = 0x85EBCA6B
"""The multipliers of `hash_components`: one per key component, then MurmurHash3's mixer."""


def table_size_for(n: int) -> int:
    """Smallest power of two >= 2 * n (and >= 16): load factor at most 1/2."""
    size = 16
    while size < 2 * n:
        size *= 2
    return size


def hash_keys(keys: jax.Array, table_size: int) -> jax.Array:
    """Home slot of each key.

    Args:
      keys: (N, K) int32, K <= 3.
      table_size: power of two.

    Returns:
      (N,) int32 slot in [0, table_size).
    """
    return hash_components([keys[..., axis] for axis in range(keys.shape[-1])], table_size)


def hash_components(components, table_size: int) -> jax.Array:
    """`hash_keys` of keys given as a list of K <= 3 int32 arrays (or scalars) of one shape:
    elementwise only, so it also runs inside Pallas kernels."""
    h = jnp.zeros(jnp.shape(components[0]), jnp.uint32)
    for axis, component in enumerate(components):
        h = h ^ (jnp.asarray(component).astype(jnp.uint32) * jnp.uint32(PRIMES[axis]))
    # Finaliser of MurmurHash3: spreads the low bits that the mask keeps.
    h = h ^ (h >> 16)
    h = h * jnp.uint32(MIX)
    h = h ^ (h >> 13)
    return (h & jnp.uint32(table_size - 1)).astype(jnp.int32)


class HashTable(NamedTuple):
    """An exact table of the distinct keys of a set of points.

    Attributes:
      owner: (T,) int32, index of the point that owns each slot, EMPTY where free.
      slot: (N,) int32, the slot of each inserted point (its key's slot); -1 where not inserted.
    """

    owner: jax.Array
    slot: jax.Array


DENSE_ROUNDS = 2
"""Probe rounds `insert` runs over all points (unrolled: no loop predicate) before it moves
the points still probing into a compact tail."""
TAIL_FRACTION = 8
"""The tail holds n // TAIL_FRACTION points (at least 1024); if more are still probing after
the dense rounds, the loop goes on over all points instead (same results, slower)."""


def insert(keys: jax.Array, valid: jax.Array, table_size: int, *, dense_rounds: int = DENSE_ROUNDS,
           tail_fraction: int | None = TAIL_FRACTION) -> HashTable:
    """Insert the keys of all valid points.

    Points with equal keys end in the same slot, owned by the lowest such index; points with
    different keys never share a slot.

    Linear probing, one slot per round: a round is a scatter-min of the claiming points'
    indices into their slots, then a compare of each point's key with its slot owner's. The
    first `dense_rounds` rounds run over every point; the few points still probing after them
    (those whose keys collided) are gathered into a tail of n // `tail_fraction` rows, and the
    remaining rounds, a while loop, touch only the tail. On a GPU a round over all points is
    several kernels plus a copy of the loop predicate, and most of 5.5 M points are done after
    the first round.

    Args:
      keys: (N, K) int32.
      valid: (N,) bool; invalid points are left out.
      table_size: power of two > number of distinct valid keys.
      dense_rounds: static, rounds over all points before the tail.
      tail_fraction: static; None: no tail (every round over all points).
    """
    n = keys.shape[0]
    index = jnp.arange(n, dtype=jnp.int32)
    owner0 = jnp.full((table_size,), EMPTY, jnp.int32)

    def probe(owner, idx, k, slot, done):
        # Only free slots may be claimed: a slot, once owned, keeps its owner.
        claim = ~done & (owner[slot] == EMPTY)
        owner = owner.at[jnp.where(claim, slot, table_size)].min(idx, mode="drop")
        held_by = owner[slot]
        same = jnp.all(keys[jnp.minimum(held_by, n - 1)] == k, axis=-1)
        done = done | ((held_by != EMPTY) & same)
        slot = jnp.where(done, slot, (slot + 1) & (table_size - 1))
        return owner, slot, done

    def until_done(owner, idx, k, slot, done):
        def body(state):
            return probe(state[0], idx, k, *state[1:])

        return jax.lax.while_loop(lambda st: ~jnp.all(st[2]), body, (owner, slot, done))

    slot, done = hash_keys(keys, table_size), ~valid
    if tail_fraction is None or n == 0:
        owner, slot, _ = until_done(owner0, index, keys, slot, done)
        return HashTable(owner=owner, slot=jnp.where(valid, slot, -1))
    owner = owner0
    for _ in range(dense_rounds):
        owner, slot, done = probe(owner, index, keys, slot, done)
    size = min(n, max(1024, n // tail_fraction))

    def with_tail(args):
        owner, slot, done = args
        rows = jnp.nonzero(~done, size=size, fill_value=n)[0].astype(jnp.int32)
        inside = rows < n
        at = jnp.minimum(rows, n - 1)
        owner, tail_slot, _ = until_done(owner, at, keys[at], slot[at], ~inside)
        return owner, slot.at[rows].set(tail_slot, mode="drop")

    def without_tail(args):
        owner, slot, _ = until_done(args[0], index, keys, *args[1:])
        return owner, slot

    owner, slot = jax.lax.cond(jnp.sum(~done) <= size, with_tail, without_tail, (owner, slot, done))
    return HashTable(owner=owner, slot=jnp.where(valid, slot, -1))


def lookup(table: HashTable, table_keys: jax.Array, queries: jax.Array) -> jax.Array:
    """Slot of each query key, or -1 where the key is not in the table.

    Args:
      table: from `insert`.
      table_keys: (N, K) int32, the keys that were inserted.
      queries: (..., K) int32.
    """
    table_size = table.owner.shape[0]
    n = table_keys.shape[0]
    flat = queries.reshape(-1, queries.shape[-1])
    slot0 = hash_keys(flat, table_size)

    def cond(state):
        _, found, done = state
        return ~jnp.all(done)

    def body(state):
        slot, found, done = state
        held_by = table.owner[slot]
        free = held_by == EMPTY
        same = ~free & jnp.all(table_keys[jnp.minimum(held_by, n - 1)] == flat, axis=-1)
        found = jnp.where(~done & same, slot, found)
        done = done | free | same
        slot = jnp.where(done, slot, (slot + 1) & (table_size - 1))
        return slot, found, done

    init = (slot0, jnp.full(slot0.shape, -1, jnp.int32), jnp.zeros(slot0.shape, bool))
    _, found, _ = jax.lax.while_loop(cond, body, init)
    return found.reshape(queries.shape[:-1])


__all__ = [
    "DENSE_ROUNDS", "EMPTY", "HashTable", "MIX", "PRIMES", "TAIL_FRACTION", "hash_components",
    "hash_keys", "insert", "lookup", "table_size_for"
]
