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
_PRIMES = (73856093, 19349663, 83492791)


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
        h = h ^ (jnp.asarray(component).astype(jnp.uint32) * jnp.uint32(_PRIMES[axis]))
    # Finaliser of MurmurHash3: spreads the low bits that the mask keeps.
    h = h ^ (h >> 16)
    h = h * jnp.uint32(0x85EBCA6B)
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


def insert(keys: jax.Array, valid: jax.Array, table_size: int) -> HashTable:
    """Insert the keys of all valid points.

    Points with equal keys end in the same slot, owned by the lowest such index; points with
    different keys never share a slot.

    Args:
      keys: (N, K) int32.
      valid: (N,) bool; invalid points are left out.
      table_size: power of two > number of distinct valid keys.
    """
    n = keys.shape[0]
    index = jnp.arange(n, dtype=jnp.int32)
    slot0 = hash_keys(keys, table_size)
    owner0 = jnp.full((table_size,), EMPTY, jnp.int32)

    def cond(state):
        _, _, done = state
        return ~jnp.all(done)

    def body(state):
        owner, slot, done = state
        # Only free slots may be claimed: a slot, once owned, keeps its owner.
        claim = ~done & (owner[slot] == EMPTY)
        owner = owner.at[jnp.where(claim, slot, table_size)].min(index, mode="drop")
        held_by = owner[slot]
        same = jnp.all(keys[jnp.minimum(held_by, n - 1)] == keys, axis=-1)
        done = done | ((held_by != EMPTY) & same)
        slot = jnp.where(done, slot, (slot + 1) & (table_size - 1))
        return owner, slot, done

    owner, slot, _ = jax.lax.while_loop(cond, body, (owner0, slot0, ~valid))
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
