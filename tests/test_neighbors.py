"""jax-md neighbour lists against brute force: initially, after motion and after a rebuild."""

import jax
import jax.numpy as jnp
import numpy as np

from helpers import make_scene
from jaxslosh.integrate import make_system


def _pairs_from_list(idx, n):
    idx = np.asarray(idx)
    pairs = set()
    for i in range(idx.shape[0]):
        for j in idx[i]:
            if j < n:
                pairs.add((i, int(j)))
    return pairs


def _brute_pairs(pos, cutoff):
    pos = np.asarray(pos)
    d2 = np.sum((pos[:, None] - pos[None]) ** 2, axis=-1)
    i, j = np.nonzero((d2 < cutoff**2) & ~np.eye(len(pos), dtype=bool))
    return set(zip(i.tolist(), j.tolist(), strict=True))


def test_neighbor_list_contains_every_interacting_pair():
    system = make_system(make_scene())
    ns = system.neighbors
    pos = system.all_positions(system.initial_position)
    n = pos.shape[0]
    nbrs = ns.allocate(pos)
    listed = _pairs_from_list(nbrs.idx, n)
    # Every pair within the cutoff is listed, and every listed pair is within cutoff + skin.
    assert _brute_pairs(pos, ns.cutoff) <= listed
    assert listed <= _brute_pairs(pos, ns.cutoff + ns.skin + 1e-12)

    # Move the fluid by less than skin / 2: no rebuild, still complete within the cutoff.
    rng = np.random.default_rng(1)
    nf = system.n_fluid
    small = jnp.asarray(rng.uniform(-1, 1, (nf, 2)) * 0.3 * ns.skin / np.sqrt(2))
    pos2 = system.all_positions(system.initial_position + small)
    nbrs2 = jax.jit(ns.update)(pos2, nbrs)
    assert np.array_equal(np.asarray(nbrs2.reference_position), np.asarray(nbrs.reference_position))
    assert _brute_pairs(pos2, ns.cutoff) <= _pairs_from_list(nbrs2.idx, n)

    # Move by more than skin / 2: rebuilt, and exact within cutoff + skin again.
    big = jnp.asarray(rng.uniform(-1, 1, (nf, 2)) * 1.5 * ns.skin)
    pos3 = system.all_positions(system.initial_position + big)
    nbrs3 = jax.jit(ns.update)(pos3, nbrs)
    assert not np.array_equal(np.asarray(nbrs3.reference_position),
                              np.asarray(nbrs.reference_position))
    if not bool(nbrs3.did_buffer_overflow):
        listed3 = _pairs_from_list(nbrs3.idx, n)
        assert _brute_pairs(pos3, ns.cutoff) <= listed3
        assert listed3 <= _brute_pairs(pos3, ns.cutoff + ns.skin + 1e-12)


def test_overflow_is_flagged_not_silent():
    system = make_system(make_scene())
    ns = system.neighbors
    pos = system.all_positions(system.initial_position)
    nbrs = ns.fns.allocate(pos + ns.offset, extra_capacity=-20)
    assert bool(nbrs.did_buffer_overflow)
