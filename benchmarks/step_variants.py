"""Each speed-up of the SPH step measured on its own (issue 8), on the Faltinsen scene after
``--warmup`` s of sloshing, for each --dx. One JSON line per variant (ms per step of the force
work: 100 kick-drift-kick steps at a fixed neighbour list, best of 3; rebuild variants: ms per
rebuild, best of 3 over 20 rebuilds):

- ``separate_passes``: continuity and momentum each gather their neighbours and evaluate the
  kernel (the step before this change);
- ``fused`` (adopted): one pair geometry shared by both passes, packed gathers;
- ``fused_diffusion_fourtakas`` / ``fused_diffusion_antuono``: the same with the density
  diffusion (jaxslosh.sph.forces.density_diffusion_rate; antuono is the scene default, the
  other rows have none, as the numba reference; their accelerations differ by the physics);
- ``fused_float_powers`` / ``fused_diffusion_antuono_float_powers``: the same with the
  powers of the Tait equation (16) and of the sound speed written as float exponents
  (x ** 7.0, x ** 3.0: an exp and a log each, per pair where they meet the neighbours'
  densities) instead of integer ones (the step before 2026-12-20's change);
- ``fused_energy_budget``: the same with the energy budget's powers (jaxslosh.sph.energy), whose
  dissipation sum shares the momentum pass's one reduction;
- ``cond_on_list_every_step``: the same, with the list passed through a ``lax.cond`` (a
  rebuild test that never fires) at every step, as a plain scan over ``SPHSystem.step`` does;
  the driver instead keeps the list loop-invariant between rebuilds;
- ``fused_capacity_1.25``: the same with jax-md's default 1.25 x capacity instead of 1.1 x;
- ``half_list``: each fluid-fluid pair once (i < j), both rows accumulated by scatter-add
  (``segment_sum``), fluid-wall pairs once from the fluid side;
- ``rebuild_jax_md`` (the default on accelerators), ``rebuild_cell_sort`` and ``rebuild_cells``
  (the default on CPU): the same list (checked equal, as sets per row) from jax-md's cell
  list, from a sort of the particles by cell with contiguous 3-cell runs per stencil row in
  XLA, and from the host cell list (numba, through ``jax.pure_callback``), for the fixed tank
  box. Each is timed inside a jitted scan, as the step calls it.

    python benchmarks/step_variants.py [--dx 0.02 0.01] [--json docs/step_variants.json]
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import time
from pathlib import Path

# isort: off
import jaxslosh  # (before jax: XLA flags and log level)
import jax
import jax.numpy as jnp
import numpy as np
# isort: on

from _report import report  # benchmarks/_report.py

from jaxslosh.engine.health import grown_capacity
from jaxslosh.engine.program import case_inputs, make_simulation
from jaxslosh.motion import body_force
from jaxslosh.sph.forces import (
    density_from_pressure,
    pair_geometry,
    pressure_from_density,
    sound_speed_at,
)
from jaxslosh.sph.integrate import SPHState
from jaxslosh.sph.neighbors import make_neighbor_search

CONFIG = Path(__file__).parents[1] / "configs" / "faltinsen_T1.3.toml"


def _best(fn, *args, repeats=3):
    jax.block_until_ready(fn(*args))
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return best


def _force_loop(complete, sy, params, steps=100):
    def run(state, nbrs):
        def body(s, _):
            v_half, pos = sy.drift(s)
            return complete(s, v_half, pos, nbrs), None
        return jax.lax.scan(body, state, None, length=steps)[0]
    return jax.jit(run)


def _separate(sy, params):
    def complete(s, v_half, pos, nbrs):
        dt = jnp.asarray(sy.dt, sy.dtype)
        drho = sy.density_rate(params, pos, v_half, s.density, nbrs.idx)       # own gather
        rho = s.density + dt * drho
        acc = sy.acceleration(params, pos, v_half, rho, s.step + 1, nbrs.idx)  # own gather
        return SPHState(pos, v_half + 0.5 * dt * acc, rho, acc, drho, s.step + 1)
    return complete


def _fused(sy, params):
    return lambda s, v_half, pos, nbrs: sy.complete(s, v_half, pos, nbrs, params)


def _half_pairs(sy, idx):
    """Host-side: the flat half list of a dense list: fluid-fluid pairs with i < j and every
    fluid-wall pair, as (i, j) index arrays."""
    nf = sy.n_fluid
    idx = np.asarray(idx[:nf])
    i = np.repeat(np.arange(nf), idx.shape[1]).reshape(idx.shape)
    keep = (idx < idx.shape[0] + sy.n_wall) & ((idx > i) | (idx >= nf))
    keep &= idx < sy.n_fluid + sy.n_wall
    return jnp.asarray(i[keep]), jnp.asarray(idx[keep])


def _half(sy, params, pair_i, pair_j):
    nf, nw = sy.n_fluid, sy.n_wall
    n = nf + nw

    def complete(s, v_half, pos, nbrs):
        dt = jnp.asarray(sy.dt, sy.dtype)
        h = params.h
        step = s.step + 1
        vel_all = jnp.concatenate([v_half, jnp.zeros((nw, 2), v_half.dtype)])
        kin = jnp.concatenate([sy.all_positions(pos), vel_all], axis=1)
        ki, kj = kin[pair_i], kin[pair_j]
        g = pair_geometry(ki[:, :2], ki[:, 2:], kj[:, None, :2], kj[:, None, 2:],
                          jnp.ones((pair_i.shape[0], 1), bool), h)
        wall = pair_j >= nf
        m_all = jnp.concatenate([sy.fluid_mass, jnp.zeros((nw,), sy.dtype)])
        fv = g.grad_factor[:, 0] * g.v_dot_r[:, 0]
        m_j = jnp.where(wall, s.density[pair_i] * sy.wall_volume, m_all[pair_j])
        drho = (jax.ops.segment_sum(m_j * fv, pair_i, n)
                + jax.ops.segment_sum(jnp.where(wall, 0.0, m_all[pair_i] * fv), pair_j, n))[:nf]
        rho = s.density + dt * drho
        p_f = pressure_from_density(rho, params)
        p_w = sy.wall_pressure(params, pos, rho, step, nbrs.idx)
        rho_w = density_from_pressure(p_w, params)
        rho_all = jnp.concatenate([rho, rho_w])
        p_all = jnp.concatenate([p_f, p_w])
        mass = jnp.concatenate([sy.fluid_mass, rho_w * sy.wall_volume])
        ri, rj = rho_all[pair_i], rho_all[pair_j]
        mu = h * jnp.minimum(g.v_dot_r[:, 0], 0.0) / (g.r2[:, 0] + 0.01 * h * h)
        c_ij = 0.5 * (sound_speed_at(ri, params) + sound_speed_at(rj, params))
        visc = -params.alpha * c_ij * mu / (0.5 * (ri + rj))
        coeff = (p_all[pair_i] / ri**2 + p_all[pair_j] / rj**2 + visc) * g.grad_factor[:, 0]
        f = coeff[:, None] * g.dr[:, 0]                      # per unit mass of the partner
        acc = (-jax.ops.segment_sum(mass[pair_j][:, None] * f, pair_i, n)
               + jax.ops.segment_sum(jnp.where(wall, 0.0, mass[pair_i])[:, None] * f,
                                     pair_j, n))[:nf]
        acc = acc + body_force(sy.motion, sy.time_of(step), pos, v_half)
        return SPHState(pos, v_half + 0.5 * dt * acc, rho, acc, drho, step)
    return complete


def _grid(search):
    """(ncx, ncz, cell width, cell height): cells at least as large as the list radius."""
    radius = search.cutoff + search.skin
    ncx, ncz = int(search.box[0] // radius), int(search.box[1] // radius)
    return ncx, ncz, search.box[0] / ncx, search.box[1] / ncz


def _cell_sort_builder(search, n, run_capacity, capacity):
    """A dense list (n, capacity) from a sort of the particles by cell (cells >= list radius),
    candidates taken as contiguous runs of 3 cells per stencil row."""
    radius = search.cutoff + search.skin
    ncx, ncz, cw, ch = _grid(search)

    def build(q):
        cx = jnp.clip((q[:, 0] / cw).astype(jnp.int32), 0, ncx - 1)
        cz = jnp.clip((q[:, 1] / ch).astype(jnp.int32), 0, ncz - 1)
        cid = cz * ncx + cx
        order = jnp.argsort(cid)
        starts = jnp.searchsorted(cid[order], jnp.arange(ncx * ncz + 1))
        rows = cz[:, None] + jnp.arange(-1, 2)
        inside = (rows >= 0) & (rows < ncz)
        rows = jnp.clip(rows, 0, ncz - 1)
        begin = starts[rows * ncx + jnp.maximum(cx - 1, 0)[:, None]]
        end = jnp.where(inside, starts[rows * ncx + jnp.minimum(cx + 1, ncx - 1)[:, None] + 1],
                        begin)
        cand = begin[..., None] + jnp.arange(run_capacity)
        valid = (cand < end[..., None]).reshape(n, -1)
        j = order[jnp.minimum(cand, n - 1)].reshape(n, -1)
        d = q[:, None, :] - q[j]
        ok = valid & (jnp.sum(d * d, -1) < radius**2) & (j != jnp.arange(n)[:, None])
        slot = jnp.cumsum(ok, axis=1) - 1
        target = jnp.where(ok, slot, capacity)
        idx = jnp.full((n, capacity + 1), n, jnp.int32).at[
            jnp.arange(n)[:, None], target].set(j)[:, :capacity]
        overflow = jnp.any(slot[:, -1] + 1 > capacity) | jnp.any(end - begin > run_capacity)
        return idx, overflow

    return build


@contextlib.contextmanager
def _float_powers():
    """The Tait and sound-speed powers as float exponents while a variant is traced."""
    from jaxslosh.sph import forces

    saved = forces.TAIT_POWER, forces.SOUND_SPEED_POWER
    forces.TAIT_POWER, forces.SOUND_SPEED_POWER = float(saved[0]), float(saved[1])
    try:
        yield
    finally:
        forces.TAIT_POWER, forces.SOUND_SPEED_POWER = saved


def measure(dx: float, warmup: float) -> list[dict]:
    scene = jaxslosh.load_scene(CONFIG, {"numerics.dx": dx, "run.duration": warmup,
                                         "run.snapshot_interval": 0.0,
                                         "numerics.density_diffusion": "none",
                                         "numerics.spray_ambient": False})
    sim = make_simulation(scene, energy_budget=False)   # the step the numba reference does
    sy, params = sim.system, sim.system.params
    state, nbrs = sy.init(params)
    inputs = case_inputs(scene, sim.system)
    chunk = jax.jit(lambda i, s, nb: sim.chunk(i, s, nb, sim.outputs_per_chunk))
    done = 0
    while done < sim.n_outputs:
        new_state, new_nbrs, meas = chunk(inputs, state, nbrs)
        if bool(new_nbrs.did_buffer_overflow):
            nbrs = sy.neighbors.allocate(sy.all_positions(state.position),
                                           grown_capacity(nbrs.max_occupancy))
            continue
        state, nbrs, done = new_state, new_nbrs, done + meas["probes/elevation"].shape[0]
    q = sy.all_positions(state.position)
    search_md = dataclasses.replace(sy.neighbors, builder="jax-md")
    search_cells = dataclasses.replace(sy.neighbors, builder="cells")
    nbrs = search_md.allocate(q)          # jax-md's (with its cell-list capacity) as template
    base = dict(dx=dx, particles=int(q.shape[0]), slots=int(nbrs.idx.shape[1]))
    rows = []

    reference = {}

    def force_row(name, complete, nb, **extra):
        loop = _force_loop(complete, sy, params)
        wall = _best(loop, state, nb)
        end = loop(state, nb)
        reference.setdefault("end", end)       # the first variant's state after 100 steps
        diff = float(jnp.max(jnp.abs(end.acceleration - reference["end"].acceleration)))
        rows.append(dict(variant=name, **base, **extra, ms_per_step=1e3 * wall / 100,
                         max_acceleration_diff_vs_separate=diff))

    # Same physics in every variant: after 100 steps the accelerations agree to round-off.
    force_row("separate_passes", _separate(sy, params), nbrs)
    force_row("fused", _fused(sy, params), nbrs)
    for form in ("fourtakas", "antuono"):      # the density diffusion's cost (other physics)
        force_row(f"fused_diffusion_{form}",
                  _fused(sy, dataclasses.replace(params, density_diffusion=form)), nbrs)
    with _float_powers():
        force_row("fused_float_powers", _fused(sy, params), nbrs)
        force_row("fused_diffusion_antuono_float_powers",
                  _fused(sy, dataclasses.replace(params, density_diffusion="antuono")), nbrs)
    sy_e = dataclasses.replace(sy, energy_budget=True)
    state_e = sy_e.init(params, nbrs)[0]
    loop_e = _force_loop(lambda s, v, p, nb: sy_e.complete(s, v, p, nb, params), sy_e, params)
    rows.append(dict(variant="fused_energy_budget", **base,
                     ms_per_step=1e3 * _best(loop_e, dataclasses.replace(
                         state, energy=state_e.energy), nbrs) / 100))

    def cond_every_step(s, v_half, pos, nb):
        q = sy.all_positions(pos)
        never = jnp.max(jnp.abs(q)) > 1e9          # not foldable, never true
        nb = jax.lax.cond(never, search_cells.rebuild, lambda q, nb: nb, q, nb)
        return sy.complete(s, v_half, pos, nb, params)
    force_row("cond_on_list_every_step", cond_every_step, nbrs)
    s125 = make_neighbor_search(-sy.neighbors.offset + sy.neighbors.cutoff + sy.neighbors.skin,
                                -sy.neighbors.offset + sy.neighbors.box
                                - sy.neighbors.cutoff - sy.neighbors.skin,
                                scene.smoothing_length, sy.neighbors.skin,
                                capacity_multiplier=1.25)
    nb125 = s125.allocate(q)
    force_row("fused_capacity_1.25", _fused(sy, params), nb125,
              slots_this=int(nb125.idx.shape[1]))
    pair_i, pair_j = _half_pairs(sy, nbrs.idx)
    force_row("half_list", _half(sy, params, pair_i, pair_j), nbrs,
              pairs=int(pair_i.shape[0]))

    # Rebuilds, at the sloshing positions (each call moves them by a tiny amount).
    qd = q + sy.neighbors.offset

    def repeat(build):
        def run(qd):
            def body(c, k):
                out = build(qd + 1e-7 * k)
                return c + jnp.sum(out[0][:, 0]).astype(c.dtype), None
            return jax.lax.scan(body, jnp.zeros((), jnp.int32), jnp.arange(20.0))[0]
        return jax.jit(run)

    jax_md = lambda x: (search_md.rebuild_fns.update(x, nbrs).idx, None)  # noqa: E731
    rows.append(dict(variant="rebuild_jax_md", **base,
                     ms_per_rebuild=1e3 * _best(repeat(jax_md), qd) / 20))
    cid_runs = _runs_capacity(sy.neighbors, qd)
    build = _cell_sort_builder(sy.neighbors, q.shape[0], cid_runs, int(nbrs.idx.shape[1]))
    idx_sort, overflow = jax.jit(build)(qd)
    same = np.array_equal(np.sort(np.asarray(idx_sort), 1),
                          np.sort(np.asarray(search_md.rebuild_fns.update(qd, nbrs).idx), 1))
    rows.append(dict(variant="rebuild_cell_sort", **base, run_capacity=cid_runs,
                     same_list_as_jax_md=bool(same) and not bool(overflow),
                     ms_per_rebuild=1e3 * _best(repeat(build), qd) / 20))
    cells = lambda x: (search_cells.rebuild(x - search_cells.offset, nbrs).idx, None)  # noqa: E731
    idx_cells = jax.jit(cells)(qd)[0]
    same = np.array_equal(np.sort(np.asarray(idx_cells), 1),
                          np.sort(np.asarray(search_md.rebuild_fns.update(qd, nbrs).idx), 1))
    rows.append(dict(variant="rebuild_cells", **base, same_list_as_jax_md=bool(same),
                     ms_per_rebuild=1e3 * _best(repeat(cells), qd) / 20))
    return rows


def _runs_capacity(search, qd) -> int:
    """1.1 x the most particles in any 3 adjacent cells of a row (host-side)."""
    ncx, ncz, cw, ch = _grid(search)
    q = np.asarray(qd)
    cx = np.clip((q[:, 0] / cw).astype(int), 0, ncx - 1)
    cz = np.clip((q[:, 1] / ch).astype(int), 0, ncz - 1)
    counts = np.zeros((ncz, ncx + 2), int)
    np.add.at(counts, (cz, cx + 1), 1)
    runs = counts[:, :-2] + counts[:, 1:-1] + counts[:, 2:]
    return int(math.ceil(1.1 * runs.max()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, nargs="+", default=[0.02, 0.01])
    ap.add_argument("--warmup", type=float, default=1.0)
    ap.add_argument("--json", help="also write the rows to this JSON file")
    args = ap.parse_args()
    report((r for dx in args.dx for r in measure(dx, args.warmup)), args.json)


if __name__ == "__main__":
    main()
