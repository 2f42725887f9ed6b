"""The exact hash table: never merges keys, even when every key collides."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxzms.kernels import hashing


# (dense_rounds, tail_fraction) over 5000 points: the default; no dense round and a tail of 1250
# rows while ~4500 points still probe (the loop goes on over all points); a tail of every
# point; no tail at all.
@pytest.mark.parametrize("rounds,tail",
                         [(hashing.DENSE_ROUNDS, hashing.TAIL_FRACTION), (0, 4), (1, 1), (0, None)])
def test_insert_groups_exactly_under_heavy_collisions(rng, rounds, tail):
    # 8 distinct keys, 5000 points, a 16-slot table: chains and collisions everywhere.
    distinct = rng.integers(-2**30, 2**30, (8, 3)).astype(np.int32)
    keys = distinct[rng.integers(0, 8, 5000)]
    valid = rng.random(5000) > 0.1
    table = hashing.insert(jnp.asarray(keys), jnp.asarray(valid), 16, dense_rounds=rounds, tail_fraction=tail)
    slot = np.asarray(table.slot)
    owner = np.asarray(table.owner)
    assert (slot[~valid] == -1).all()
    for i in np.flatnonzero(valid):
        same = np.flatnonzero(valid & np.all(keys == keys[i], axis=1))
        assert (slot[same] == slot[i]).all()
        assert owner[slot[i]] == same.min()  # lowest index owns: deterministic
    assert len(set(slot[valid])) == len({tuple(k) for k in keys[valid]})
    queries = np.concatenate([distinct, distinct + 7])
    found = np.asarray(hashing.lookup(table, jnp.asarray(keys), jnp.asarray(queries)))
    present = {tuple(k) for k in keys[valid]}
    for q, s in zip(queries, found):
        if tuple(q) in present:
            assert s >= 0 and (keys[owner[s]] == q).all()
        else:
            assert s == -1


def test_table_size_is_power_of_two_with_room():
    for n in [0, 1, 7, 8, 1000, 5_529_600]:
        t = hashing.table_size_for(n)
        assert t & (t - 1) == 0 and t >= 2 * n and t >= 16
