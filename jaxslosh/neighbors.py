"""Neighbour lists: jax-md's cell-list ``neighbor_list`` over fluid + wall particles.

The list is built with cutoff 3h + skin and rebuilt (inside the jitted step, by jax-md's own
displacement test) only when some particle has moved more than skin / 2 since the last build.
Its capacity is static, 1.1 x the densest row at allocation (jax-md's default 1.25 x costs
13-30 % more force work per step at dx = 0.01-0.02, every slot being evaluated at every
step: benchmarks/step_variants.py). Overflow sets a flag that the driver reads on the host
after every chunk, then it reallocates with 20 % more slots and recomputes that chunk. A pair
is never silently dropped: results of an overflowed chunk are discarded, not written.

jax-md's cell list needs coordinates in [0, box); tank coordinates (origin at the inner lower
left corner, walls at negative x and z) are shifted by ``offset`` before every call.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from jax_md import partition, space

from jaxslosh.kernels import SUPPORT

__all__ = ["NeighborSearch", "make_neighbor_search"]


@dataclass(frozen=True)
class NeighborSearch:
    """jax-md neighbour functions for one particle layout (static, not a pytree)."""

    fns: partition.NeighborListFns
    rebuild_fns: partition.NeighborListFns   # same list radius, rebuilds unconditionally
    offset: np.ndarray        # (2,) m, added to tank coordinates
    box: np.ndarray           # (2,) m, size of the search domain
    cutoff: float             # interaction radius 3h (m)
    skin: float               # m

    def allocate(self, positions, capacity: int | None = None, exact: bool = False):
        """A new list for ``positions`` (N, 2).

        By default it is sized at 1.1 x the current maximum occupancy; ``capacity`` raises
        that to at least ``capacity`` slots per particle, or with ``exact=True`` sets it to
        exactly ``capacity`` (which may overflow at once: used to test the recovery).
        """
        q = positions + self.offset
        nbrs = self.fns.allocate(q)
        if capacity is None:
            return nbrs
        if not exact:
            if nbrs.max_occupancy < capacity:
                nbrs = self.fns.allocate(q, extra_capacity=int(capacity - nbrs.max_occupancy))
            return nbrs
        n = q.shape[0]
        occupancy = int(jnp.max(jnp.sum(nbrs.idx < n, axis=1)))
        width = nbrs.idx.shape[1]
        idx = nbrs.idx[:, :capacity] if capacity <= width else jnp.pad(
            nbrs.idx, ((0, 0), (0, capacity - width)), constant_values=n)
        error = nbrs.error.update(partition.PartitionErrorCode.NEIGHBOR_LIST_OVERFLOW,
                                  jnp.asarray(occupancy > capacity))
        return dataclasses.replace(nbrs, idx=idx, error=error, max_occupancy=int(capacity))

    def update(self, positions, nbrs):
        """Update (rebuilding only if needed) inside jit."""
        return self.fns.update(positions + self.offset, nbrs)

    # ---------------------------------------------------------------- batches of cases
    def allocate_batch(self, positions, capacity: int | None = None, exact: bool = False):
        """One list per case for ``positions`` (C, N, 2), stacked, with a single capacity
        (that of the most crowded case, or at least ``capacity``; exactly ``capacity`` with
        ``exact=True``, which may overflow: used to test the recovery) so that the batch is
        one pytree. Host-side (not jittable), like :meth:`allocate`."""
        q = np.asarray(positions) + self.offset
        lists = [self.fns.allocate(jnp.asarray(qc)) for qc in q]
        slots = max([nb.max_occupancy for nb in lists] + [capacity or 0])
        if exact and capacity is not None:
            slots = capacity
        cells = max(nb.cell_list_capacity or 0 for nb in lists) or None
        template = dataclasses.replace(lists[0], max_occupancy=int(slots),
                                       cell_list_capacity=cells)
        return _rebuild_all(self.rebuild_fns, jnp.asarray(q), template)

    def update_batch(self, positions, nbrs):
        """Update a batch of lists (C, N, ...) inside jit with one shared criterion: all are
        rebuilt when any particle of any case has moved more than skin / 2 since the last
        build, else none is. (jax-md's own per-list test would become a rebuild at every
        step under vmap.) Returns (lists, rebuilt)."""
        q = positions + self.offset
        moved = jnp.max(jnp.sum((q - nbrs.reference_position) ** 2, axis=-1))
        rebuild = moved > (0.5 * self.skin) ** 2
        new = jax.lax.cond(rebuild, lambda nb: jax.vmap(self.rebuild_fns.update)(q, nb),
                           lambda nb: nb, nbrs)
        return new, rebuild

    def inside(self, positions):
        """Boolean (N,): inside the search domain (outside it the cell list is not valid)."""
        q = positions + self.offset
        return jnp.all((q >= 0.0) & (q < self.box), axis=-1)


def make_neighbor_search(lower: np.ndarray, upper: np.ndarray, h: float, skin: float,
                         capacity_multiplier: float = 1.1) -> NeighborSearch:
    """Neighbour search for particles within the box [lower, upper] (tank coordinates, m)."""
    cutoff = SUPPORT * h
    margin = cutoff + skin
    offset = -np.asarray(lower, float) + margin
    box = np.asarray(upper, float) - np.asarray(lower, float) + 2 * margin
    displacement, _ = space.free()
    fns = partition.neighbor_list(
        displacement, jnp.asarray(box), r_cutoff=cutoff, dr_threshold=skin,
        capacity_multiplier=capacity_multiplier, format=partition.NeighborListFormat.Dense,
        mask_self=True)
    # dr_threshold = 0 makes jax-md rebuild on every call; its list radius is then r_cutoff,
    # so r_cutoff = cutoff + skin gives the same list as ``fns`` builds.
    rebuild_fns = partition.neighbor_list(
        displacement, jnp.asarray(box), r_cutoff=cutoff + skin, dr_threshold=0.0,
        capacity_multiplier=capacity_multiplier, format=partition.NeighborListFormat.Dense,
        mask_self=True)
    return NeighborSearch(fns=fns, rebuild_fns=rebuild_fns, offset=offset, box=box,
                          cutoff=cutoff, skin=skin)


def _rebuild_all(rebuild_fns, q, template):
    """Rebuild ``template`` (a list whose static capacities are kept) at each case's
    positions q (C, N, 2)."""
    return jax.jit(jax.vmap(rebuild_fns.update, in_axes=(0, None)))(q, template)
