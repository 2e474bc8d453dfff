"""Neighbour lists over fluid + wall particles: a dense list of every pair within 3h + skin.

The list is rebuilt (inside the jitted step) only when some particle has moved more than
skin / 2 since the last build, so between builds it still holds every pair within the kernel
support 3h. Two builders make the same list (the same set of pairs per row, in another
order):

- ``"cells"`` (default on CPU): a cell list for the fixed tank box built on the host by a
  compiled (numba) counting sort into cells of at least half the list radius and a 5 x 5
  cell stencil, called from the jitted step as an XLA custom call (:func:`ffi_neighbor_list`:
  the numba code is registered with XLA's FFI, so no Python runs at a rebuild and the
  persistent compilation cache can hold the step; positions are passed under
  ``stop_gradient``: the list is integer data, never differentiated). At
  dx = 0.01 (12,024 particles) a build costs 3.2 ms against 28.6 ms for jax-md's on two
  cores, both inside a jitted scan (benchmarks/step_variants.py): XLA's CPU scatter and
  cumsum, which jax-md's compaction needs, are slow, and in the impacts of the paper's 50 s
  ceiling case the list is rebuilt every 5-10 steps.
- ``"jax-md"`` (default on accelerators): jax-md's cell-list ``neighbor_list``, all on the
  device (a host callback would copy positions to the host at every build).

``JAXSLOSH_NEIGHBORS=cells|jax-md`` overrides the choice for a process. Both keep a static
capacity, 1.1 x the densest row at allocation (jax-md's default 1.25 x costs 13-30 % more
force work per step, every slot being evaluated at every step). Overflow sets the list's
error flag, which the driver reads on the host after every chunk; it then reallocates with
20 % more slots and recomputes that chunk. A pair is never silently dropped: results of an
overflowed chunk are discarded, not written.

The search domain is [0, box); tank coordinates (origin at the inner lower left corner,
walls at negative x and z) are shifted by ``offset`` before every build. A particle outside
the domain (spray thrown above an open tank) still gets every pair within the list radius
from both builders: the host builder files it in the nearest edge cell (clamping never
lengthens a distance, and the 5 x 5 stencil reaches the list radius from any cell), jax-md's
cell list hashes it periodically (tests/test_neighbors.py).
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import functools
import math
import os
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jaxslosh.sph.kernels import support

# A new list's slots: at least this many times the mean count pi R^2 / (sx sz) of a
# disordered liquid within the list radius R (make_neighbor_search).
DISORDERED_SHARE = 1.15

__all__ = ["NeighborSearch", "HostNeighborList", "make_neighbor_search", "host_neighbor_list",
           "ffi_neighbor_list", "BUILDERS", "default_builder"]

BUILDERS = ("cells", "jax-md")


@functools.cache
def _jax_md():
    """jax-md's ``partition`` and ``space``, imported at first use: importing jax-md takes
    8-10 s on 2 CPU cores (its package imports every module, and ``rigid_body`` runs JAX
    at import), which a run with the host builder (the default on CPU) does not need."""
    from jax_md import partition, space

    return partition, space


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class HostNeighborList:
    """A dense neighbour list built by the host cell list: the same fields and properties
    as jax-md's ``NeighborList`` that the engine reads (a pytree; leading batch axes on the
    array fields for a batch of cases)."""

    idx: jax.Array                 # (N, max_occupancy) int32, padded with N
    reference_position: jax.Array  # (N, 2) search coordinates at the build (m)
    overflow: jax.Array            # () bool: some row had more neighbours than slots
    max_occupancy: int = dataclasses.field(metadata=dict(static=True))

    cell_list_capacity = None      # the host cell list has no capacity to overflow

    @property
    def did_buffer_overflow(self) -> jax.Array:
        return self.overflow


def default_builder() -> str:
    """``JAXSLOSH_NEIGHBORS`` if set, else ``"cells"`` on CPU and ``"jax-md"`` elsewhere."""
    chosen = os.environ.get("JAXSLOSH_NEIGHBORS")
    if chosen:
        return _checked_builder("JAXSLOSH_NEIGHBORS", chosen)
    return "cells" if jax.default_backend() == "cpu" else "jax-md"


def _checked_builder(name: str, value: str) -> str:
    if value not in BUILDERS:
        raise ValueError(f"{name}={value!r}: allowed values are "
                         + ", ".join(repr(b) for b in BUILDERS))
    return value


@dataclass(frozen=True)
class CellGrid:
    """The host builder's cells: ``shape`` = (nx, nz) cells of ``size`` (m, m), each at least
    half the list radius, covering the search box."""

    shape: tuple[int, int]
    size: tuple[float, float]
    radius: float             # list radius 3h + skin (m)


@functools.cache
def _cell_kernels():
    """The numba kernels (compiled at first use; numba is imported only then)."""
    import numba

    @numba.njit(nogil=True, cache=True)
    def sort_into_cells(q, width, height, nx, nz):
        """Counting sort by cell: (cell of each particle (N,), start of each cell in the
        sorted order (cells + 1,), sorted order (N,), sorted x (N,), sorted z (N,))."""
        n = q.shape[0]
        cell = np.empty(n, np.int32)
        start = np.zeros(nx * nz + 1, np.int32)
        for i in range(n):
            cx = min(max(int(q[i, 0] / width), 0), nx - 1)
            cz = min(max(int(q[i, 1] / height), 0), nz - 1)
            cell[i] = cz * nx + cx
            start[cell[i] + 1] += 1
        for c in range(nx * nz):
            start[c + 1] += start[c]
        fill = start[:-1].copy()
        order = np.empty(n, np.int32)       # stable: a cell keeps the index order
        xs = np.empty(n, q.dtype)
        zs = np.empty(n, q.dtype)
        for i in range(n):
            p = fill[cell[i]]
            order[p] = i
            xs[p] = q[i, 0]
            zs[p] = q[i, 1]
            fill[cell[i]] += 1
        return cell, start, order, xs, zs

    @numba.njit(nogil=True, cache=True)
    def fill_rows(first, last, cell, start, order, xs, zs, nx, nz, radius2, idx):
        """Rows of the particles at sorted positions first..last-1: neighbours within
        sqrt(radius2) from the 5 x 5 cells around each (padding N); returns the densest
        row's count (which may exceed the capacity: overflow)."""
        n = order.shape[0]
        capacity = idx.shape[1]
        densest = 0
        row_buffer = np.empty(n + 1, np.int32)   # candidates are written before the test
        for pi in range(first, last):
            i = order[pi]
            cx = cell[i] % nx
            cz = cell[i] // nx
            lo_x = max(cx - 2, 0)
            hi_x = min(cx + 2, nx - 1)
            x = xs[pi]
            z = zs[pi]
            count = 0
            for row in range(max(cz - 2, 0), min(cz + 2, nz - 1) + 1):
                # the 5 cells of a stencil row are contiguous in the sorted order; branch-free
                for p in range(start[row * nx + lo_x], start[row * nx + hi_x + 1]):
                    dx = xs[p] - x
                    dz = zs[p] - z
                    row_buffer[count] = order[p]
                    count += (dx * dx + dz * dz < radius2) & (p != pi)
            kept = min(count, capacity)
            idx[i, :kept] = row_buffer[:kept]
            idx[i, kept:] = n
            densest = max(densest, count)
        return densest

    return sort_into_cells, fill_rows


_THREADS = max(1, min(os.cpu_count() or 1, 8))


@functools.cache
def _helpers() -> concurrent.futures.ThreadPoolExecutor:
    """The host builder's helper threads (one per core beyond the caller's, at most 7),
    started at first use."""
    return concurrent.futures.ThreadPoolExecutor(max(_THREADS - 1, 1),
                                                 thread_name_prefix="jaxslosh-cells")


def host_neighbor_list(q: np.ndarray, grid: CellGrid, capacity: int):
    """Dense lists of positions ``q`` (..., N, 2) (search coordinates, m): (idx (..., N,
    capacity) int32, densest row (...) int32). Host-side numpy; any leading batch axes. The
    rows are shared out among the calling thread and one helper per further core (the
    kernels release the GIL; inside a jitted step the caller is XLA's thread, idle
    otherwise)."""
    q = np.asarray(q)
    lead, n = q.shape[:-2], q.shape[-2]
    flat = q.reshape((-1, n, 2))
    idx = np.empty((flat.shape[0], n, capacity), np.int32)
    densest = np.empty(flat.shape[0], np.int32)
    sort_into_cells, fill_rows = _cell_kernels()
    bounds = np.linspace(0, n, _THREADS + 1).astype(int)
    for c in range(flat.shape[0]):
        cells = sort_into_cells(flat[c], grid.size[0], grid.size[1], *grid.shape)
        rest = (*cells, *grid.shape, grid.radius**2, idx[c])
        helped = [_helpers().submit(fill_rows, a, b, *rest)
                  for a, b in zip(bounds[1:-1], bounds[2:], strict=True)]
        own = fill_rows(bounds[0], bounds[1], *rest)
        densest[c] = max([own] + [h.result() for h in helped])
    return idx.reshape(lead + (n, capacity)), densest.reshape(lead)


# ---------------------------------------------------------------- the builder as an XLA call
FFI_TARGET = "jaxslosh_cell_list"

# Offsets into XLA's FFI structs (jaxlib/include/xla/ffi/api/c_api.h, API 0.3), in 8-byte
# words: XLA_FFI_CallFrame {struct_size, extension_start, api, ctx, stage, args {struct_size,
# extension_start, size, types, args}, rets {struct_size, extension_start, size, types,
# rets}, ...}; XLA_FFI_Buffer {struct_size, extension_start, dtype, data, rank, dims}.
_FRAME_EXTENSION, _FRAME_STAGE, _FRAME_ARGS, _FRAME_RETS = 1, 4, 9, 14
_BUFFER_DTYPE, _BUFFER_DATA, _BUFFER_RANK, _BUFFER_DIMS = 2, 3, 4, 5
_EXECUTE, _METADATA, _F32 = 3, 1, 11
_FFI_API_VERSION = (0, 3)


@functools.cache
def _ffi_registered() -> bool:
    """Register the cell-list builder with XLA as an FFI handler (once per process): a numba
    ``cfunc`` with the C signature ``XLA_FFI_Error* (XLA_FFI_CallFrame*)`` that reads its
    buffers from the call frame and runs the same counting sort and rows as
    :func:`host_neighbor_list`, on XLA's thread. No Python runs at a rebuild, and a program
    that calls it is a plain custom call: JAX's persistent compilation cache can hold it,
    which it cannot hold a program with a ``pure_callback``."""
    import ctypes

    import numba
    from numba import carray, types
    from numba.extending import intrinsic

    sort_into_cells, fill_rows = _cell_kernels()

    def pointer_cast(kind):
        @intrinsic
        def cast(typingctx, address):
            def codegen(context, builder, signature, args):
                return builder.inttoptr(args[0],
                                        context.get_value_type(signature.return_type))
            return types.CPointer(kind)(types.int64), codegen
        return cast

    words, ints, floats32, floats64 = (pointer_cast(k) for k in (
        types.int64, types.int32, types.float32, types.float64))

    @numba.njit(nogil=True, cache=True)
    def build(q, grid, idx, densest):
        """Rows and densest count of each case c of q (C, N, 2) into idx (C, N, K)."""
        width, height, radius2, nx, nz = grid[0], grid[1], grid[2], int(grid[3]), int(grid[4])
        for c in range(q.shape[0]):
            cells = sort_into_cells(q[c], width, height, nx, nz)
            densest[c] = fill_rows(0, q.shape[1], *cells, nx, nz, radius2, idx[c])

    @numba.cfunc(types.int64(types.CPointer(types.int64)), nopython=True)
    def handler(frame_address):
        frame = carray(frame_address, (20,))
        if frame[_FRAME_EXTENSION] != 0:       # XLA asks for the handler's metadata
            extension = carray(words(frame[_FRAME_EXTENSION]), (4,))
            if (extension[1] & 0xFFFFFFFF) == _METADATA:
                metadata = carray(ints(extension[3]), (10,))
                metadata[6], metadata[7] = _FFI_API_VERSION
                metadata[8] = 0                # no traits
            return 0
        if (frame[_FRAME_STAGE] & 0xFFFFFFFF) != _EXECUTE:
            return 0
        args = carray(words(frame[_FRAME_ARGS]), (2,))
        rets = carray(words(frame[_FRAME_RETS]), (2,))
        q_buf, grid_buf = carray(words(args[0]), (6,)), carray(words(args[1]), (6,))
        idx_buf, densest_buf = carray(words(rets[0]), (6,)), carray(words(rets[1]), (6,))
        rank = q_buf[_BUFFER_RANK]
        dims = carray(words(q_buf[_BUFFER_DIMS]), (rank,))
        n = dims[rank - 2]
        cases = 1
        for k in range(rank - 2):
            cases *= dims[k]
        capacity = carray(words(idx_buf[_BUFFER_DIMS]), (rank,))[rank - 1]
        grid = carray(floats64(grid_buf[_BUFFER_DATA]), (5,))
        idx = carray(ints(idx_buf[_BUFFER_DATA]), (cases, n, capacity))
        densest = carray(ints(densest_buf[_BUFFER_DATA]), (cases,))
        if (q_buf[_BUFFER_DTYPE] & 0xFFFFFFFF) == _F32:
            build(carray(floats32(q_buf[_BUFFER_DATA]), (cases, n, 2)), grid, idx, densest)
        else:
            build(carray(floats64(q_buf[_BUFFER_DATA]), (cases, n, 2)), grid, idx, densest)
        return 0

    address = ctypes.cast(handler.address, ctypes.c_void_p).value
    jax.ffi.register_ffi_target(FFI_TARGET, jax.ffi.pycapsule(address), platform="cpu")
    _ffi_registered.handler = handler          # keep the compiled function alive
    return True


def ffi_neighbor_list(q, grid: CellGrid, capacity: int):
    """:func:`host_neighbor_list` as an XLA custom call inside jit: (idx (..., N, capacity)
    int32, densest row (...) int32) at search coordinates q (..., N, 2) (any leading batch
    axes; float32 or float64), the same lists bit for bit."""
    _ffi_registered()
    # The grid's float64 constants travel as their bits (int32 pairs), so that float32 runs
    # need no x64 and compare with the same float64 radius as the host builder.
    grid_bits = np.array([*grid.size, grid.radius ** 2, *grid.shape], np.float64)
    lead, n = q.shape[:-2], q.shape[-2]
    shapes = (jax.ShapeDtypeStruct(lead + (n, capacity), jnp.int32),
              jax.ShapeDtypeStruct(lead, jnp.int32))
    return jax.ffi.ffi_call(FFI_TARGET, shapes, vmap_method="expand_dims")(
        q, jnp.asarray(grid_bits.view(np.int32)))


@dataclass(frozen=True)
class NeighborSearch:
    """Neighbour functions for one particle layout (static, not a pytree)."""

    offset: np.ndarray        # (2,) m, added to tank coordinates
    box: np.ndarray           # (2,) m, size of the search domain
    cutoff: float             # interaction radius: the kernel's support, 3h or 2h (m)
    skin: float               # m
    builder: str = "cells"    # "cells" (host cell list) or "jax-md"
    grid: CellGrid | None = None
    capacity_multiplier: float = 1.1
    min_capacity: int = 0     # slots a new list gets at least (make_neighbor_search)

    # ---------------------------------------------------------------- jax-md's functions
    @functools.cached_property
    def fns(self):
        """jax-md's list functions (its ``neighbor_list``; jax-md is imported here)."""
        return self._jax_md_fns(self.cutoff, self.skin)

    @functools.cached_property
    def rebuild_fns(self):
        """jax-md's list functions that rebuild on every call: dr_threshold = 0 makes jax-md
        rebuild always, and its list radius is then r_cutoff, so r_cutoff = cutoff + skin
        gives the same list as :attr:`fns` builds."""
        return self._jax_md_fns(self.cutoff + self.skin, 0.0)

    def _jax_md_fns(self, r_cutoff: float, dr_threshold: float):
        """jax-md's dense list functions in the search box, made outside any trace (the
        first use may be inside one, and they are cached)."""
        partition, space = _jax_md()
        with jax.ensure_compile_time_eval():
            return partition.neighbor_list(
                space.free()[0], jnp.asarray(self.box), r_cutoff=r_cutoff,
                dr_threshold=dr_threshold, capacity_multiplier=self.capacity_multiplier,
                format=partition.NeighborListFormat.Dense, mask_self=True)

    # ---------------------------------------------------------------- one case
    def allocate(self, positions, capacity: int | None = None, exact: bool = False):
        """A new list for ``positions`` (N, 2), host-side.

        By default it is sized at 1.1 x the current densest row, and at least
        ``min_capacity``; ``capacity`` raises that to at least ``capacity`` slots per
        particle, or with ``exact=True`` sets it to exactly ``capacity`` (which may overflow
        at once: used to test the recovery).
        """
        capacity = self._floor(capacity, exact)
        q = positions + self.offset
        if self.builder == "cells":
            densest = int(host_neighbor_list(np.asarray(q), self.grid, 0)[1])
            return self._new_list(jnp.asarray(q), densest, capacity, exact)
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
        overflow = _jax_md()[0].PartitionErrorCode.NEIGHBOR_LIST_OVERFLOW
        error = nbrs.error.update(overflow, jnp.asarray(occupancy > capacity))
        return dataclasses.replace(nbrs, idx=idx, error=error, max_occupancy=int(capacity))

    def new_capacity(self, positions) -> int:
        """The slots per particle :meth:`allocate` gives a new list for ``positions`` (N, 2),
        without building the list (host-side; the host builder only counts its densest
        row)."""
        if self.builder == "cells":
            q = np.asarray(positions) + self.offset
            densest = int(host_neighbor_list(q, self.grid, 0)[1])
            return self._slots(densest, self._floor(None, False), False)
        return int(self.allocate(positions).max_occupancy)

    def needs_rebuild(self, positions, nbrs):
        """Whether some particle (of any case, for a batch) has moved more than skin / 2
        since the list was built: () bool, jittable."""
        moved = jnp.max(jnp.sum((positions + self.offset - nbrs.reference_position) ** 2,
                                axis=-1))
        return moved > (0.5 * self.skin) ** 2

    def update(self, positions, nbrs):
        """The list at ``positions`` (N, 2) inside jit: rebuilt (:meth:`rebuild`) if some
        particle has moved more than skin / 2 since the last build, else as it is. Returns
        (list, rebuilt)."""
        rebuilt = self.needs_rebuild(positions, nbrs)
        nbrs = jax.lax.cond(rebuilt, self.rebuild, lambda q, nb: nb, positions, nbrs)
        return nbrs, rebuilt

    def rebuild(self, positions, nbrs):
        """The list rebuilt unconditionally at ``positions`` (N, 2) (tank coordinates), keeping
        its capacity; jittable."""
        q = positions + self.offset
        if self.builder == "jax-md":
            return self.rebuild_fns.update(q, nbrs)
        return self._rebuild(q, nbrs)

    # ---------------------------------------------------------------- batches of cases
    def allocate_batch(self, positions, capacity: int | None = None, exact: bool = False):
        """One list per case for ``positions`` (C, N, 2), stacked, with a single capacity
        (that of the most crowded case, or at least ``capacity``; exactly ``capacity`` with
        ``exact=True``, which may overflow: used to test the recovery) so that the batch is
        one pytree. Host-side (not jittable), like :meth:`allocate`."""
        capacity = self._floor(capacity, exact)
        q = np.asarray(positions) + self.offset
        if self.builder == "cells":
            densest = int(np.max(host_neighbor_list(q, self.grid, 0)[1]))
            template = self._new_list(jnp.asarray(q[0]), densest, capacity, exact)
        else:
            lists = [self.fns.allocate(jnp.asarray(qc)) for qc in q]
            slots = max([nb.max_occupancy for nb in lists] + [capacity or 0])
            if exact and capacity is not None:
                slots = capacity
            cells = max(nb.cell_list_capacity or 0 for nb in lists) or None
            template = dataclasses.replace(lists[0], max_occupancy=int(slots),
                                           cell_list_capacity=cells)
        return jax.jit(jax.vmap(self.rebuild, in_axes=(0, None)))(jnp.asarray(positions),
                                                                  template)

    def cleared(self, nbrs, cell_list_capacity: int | None = None):
        """``nbrs`` with its overflow flag cleared (and, for jax-md's list, its cell-list
        capacity set): a list restored from a checkpoint."""
        if isinstance(nbrs, HostNeighborList):
            return dataclasses.replace(nbrs, overflow=jnp.zeros_like(nbrs.overflow))
        return dataclasses.replace(nbrs, cell_list_capacity=cell_list_capacity,
                                   error=type(nbrs.error)(jnp.zeros_like(nbrs.error.code)))

    def inside(self, positions):
        """Boolean (N,): inside the search domain (the health checks count a fluid particle
        out of it through a wall, the bottom or a ceiling as lost, and stop the run)."""
        q = positions + self.offset
        return jnp.all((q >= 0.0) & (q < self.box), axis=-1)

    # ---------------------------------------------------------------- the host builder
    def _floor(self, capacity: int | None, exact: bool) -> int | None:
        """``capacity`` raised to ``min_capacity`` (unless exact)."""
        if exact or not self.min_capacity:
            return capacity
        return max(capacity or 0, self.min_capacity)

    def _slots(self, densest: int, capacity: int | None, exact: bool) -> int:
        """jax-md's sizing rule: capacity_multiplier x the densest row, at least / exactly
        ``capacity``."""
        slots = int(densest * self.capacity_multiplier)
        if capacity is not None:
            slots = int(capacity) if exact else max(slots, int(capacity))
        return slots

    def _new_list(self, q, densest: int, capacity: int | None, exact: bool):
        """A host-built list at q (N, 2) with jax-md's sizing rule (capacity_multiplier x the
        densest row, at least / exactly ``capacity``)."""
        slots = self._slots(densest, capacity, exact)
        template = HostNeighborList(idx=jnp.zeros((q.shape[0], slots), jnp.int32),
                                    reference_position=q, overflow=jnp.zeros((), bool),
                                    max_occupancy=slots)
        return jax.jit(self._rebuild)(q, template)

    def _rebuild(self, q, nbrs):
        """The list rebuilt at search coordinates q (N, 2) by the cell list, called by XLA
        (:func:`ffi_neighbor_list`; jittable, vmappable: a batch of cases is built in one
        call)."""
        slots = nbrs.idx.shape[-1]
        idx, densest = ffi_neighbor_list(jax.lax.stop_gradient(q), self.grid, slots)
        return dataclasses.replace(nbrs, idx=idx, reference_position=q,
                                   overflow=nbrs.overflow | (densest > slots))


def make_neighbor_search(lower: np.ndarray, upper: np.ndarray, h: float, skin: float,
                         capacity_multiplier: float = 1.1,
                         builder: str | None = None,
                         kernel: str = "gaussian_c1",
                         spacing: tuple[float, float] | None = None) -> NeighborSearch:
    """Neighbour search for particles within the box [lower, upper] (tank coordinates, m),
    pairs within the support of ``kernel`` (:func:`jaxslosh.sph.kernels.support` h) + skin.
    ``builder``: "cells" or "jax-md" (default: :func:`default_builder`).

    Given the particles' ``spacing`` (sx, sz) in m, a new list has at least
    DISORDERED_SHARE pi R^2 / (sx sz) slots, R the list radius: the lattice's densest row
    sits just inside a shell of neighbours (at R = 2.95 dx, 24 within R and 12 more between
    R and 3.16 dx), which the first steps' disorder brings in, so 1.1 x the lattice's count
    overflowed at the first chunk (a second compilation) where R is a few spacings (the
    Wendland kernel's 2h); pi R^2 / (sx sz) is the mean count of a disordered liquid."""
    builder = default_builder() if builder is None else _checked_builder("builder", builder)
    cutoff = support(kernel) * h
    margin = cutoff + skin
    offset = -np.asarray(lower, float) + margin
    box = np.asarray(upper, float) - np.asarray(lower, float) + 2 * margin
    radius = cutoff + skin
    shape = tuple(max(int(b // (0.5 * radius)), 1) for b in box)
    grid = CellGrid(shape=shape, size=tuple(float(b / s) for b, s in zip(box, shape,
                                                                         strict=True)),
                    radius=radius)
    floor = 0 if spacing is None else int(math.ceil(
        DISORDERED_SHARE * math.pi * radius**2 / (spacing[0] * spacing[1])))
    return NeighborSearch(offset=offset, box=box,
                          cutoff=cutoff, skin=skin, builder=builder, grid=grid,
                          capacity_multiplier=capacity_multiplier, min_capacity=floor)
