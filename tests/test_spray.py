"""Spray at ambient pressure (numerics.spray_ambient, jaxslosh.sph.forces.sparse_support and
ambient_spray): a particle whose kernel support is too sparse to renormalise (det M_i <= 0.05)
is held at rho >= rho0 after each density drift, so a detached droplet carries no tension; what
the hold adds is given back as the droplet's support refills, so it rejoins the liquid at the
density it left with; the bulk and a still tank are untouched (no row of the lattice is that
sparse: det M_i >= 0.11 at the corners of the free surface, 1 inside)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import make_scene
from jaxslosh.sph.forces import RENORMALIZATION_MIN_DET, ambient_spray, sparse_support
from jaxslosh.sph.integrate import make_system


def _sparse_rows(system, position, density):
    nbrs = system.neighbors.allocate(system.all_positions(position))
    j, mask, pairs, thermo = system.fluid_pairs(system.params, position,
                                                jnp.zeros_like(position), nbrs.idx, density)
    return np.asarray(sparse_support(pairs, thermo[..., 1] / thermo[..., 0],
                                     mask & (j < system.n_fluid)))


def _with_droplet(system, rho_droplet):
    """The small test tank with three of its top-row particles moved to a horizontal line
    0.2 m above the surface (det M = 0 there: no vertical extent) at rho_droplet, moving apart
    at 0.2 m/s, and a fourth alone 0.1 m further up."""
    pos = np.array(system.initial_position)
    rho = np.array(system.initial_density)
    vel = np.zeros_like(pos)
    # four top-row particles apart from each other and from the walls (not np.argsort's
    # pick among the row's equal heights, which depends on the machine's sort: two adjacent
    # at the wall leave the corner particle beside the gap too sparse itself)
    row = np.flatnonzero(np.isclose(pos[:, 1], pos[:, 1].max()))
    top = np.array([row[np.argmin(np.abs(pos[row, 0] - x))] for x in (0.2, 0.3, 0.4, 0.5)])
    dx = system.spacing[0]
    pos[top] = [[0.3, 0.5], [0.3 + dx, 0.5], [0.3 + 2 * dx, 0.5], [0.5, 0.6]]
    vel[top[:3], 0] = [-0.2, 0.0, 0.2]
    rho[top] = rho_droplet
    system = dataclasses.replace(system, initial_position=jnp.asarray(pos),
                                 initial_density=jnp.asarray(rho),
                                 initial_velocity=jnp.asarray(vel))
    return system, top


def test_the_still_lattice_has_no_spray_and_a_droplet_is_spray():
    system = make_system(make_scene(numerics={"spray_ambient": True}))
    assert not _sparse_rows(system, system.initial_position, system.initial_density).any()
    droplet, top = _with_droplet(system, 1000.0)
    sparse = _sparse_rows(droplet, droplet.initial_position, droplet.initial_density)
    assert sparse[top].all() and sparse.sum() == len(top)
    assert RENORMALIZATION_MIN_DET < 0.11     # the margin to the lattice's sparsest rows


@pytest.mark.parametrize("form", ["none", "antuono"])
def test_a_droplet_in_tension_is_held_at_ambient_and_the_bulk_is_untouched(form):
    """A droplet at 0.95 rho0 (p = -0.3 B: tension), one step: held at rho0 with the rule,
    below it without, and every other particle's density the same both ways."""
    densities = {}
    for ambient in (True, False):
        system = make_system(make_scene(numerics={"density_diffusion": form,
                                                  "spray_ambient": ambient}))
        droplet, top = _with_droplet(system, 0.95 * 1000.0)
        state, nbrs = droplet.init()
        state, _, _ = droplet.step(state, nbrs)
        densities[ambient] = np.asarray(state.density)
    rest = np.setdiff1d(np.arange(len(densities[True])), top)
    assert np.all(densities[True][top] >= 1000.0)
    assert np.all(densities[False][top] < 0.96 * 1000.0)
    np.testing.assert_array_equal(densities[True][rest], densities[False][rest])


def _detach_and_rejoin(offset_kept: bool, steps: int = 400, lift: float = 0.15):
    """The density of one free-surface particle of the still test tank carried straight up
    by ``lift`` (m, beyond the kernel's reach 3h = 0.0975 m) and back down to where it
    started at constant speed, the rest held still: eq. (7) integrated step by step with the
    spray rule (:func:`ambient_spray`), keeping its offset or (``offset_kept`` False, the
    rule of the releases before the offset) forgetting it at each step."""
    system = make_system(make_scene(numerics={"spray_ambient": True}))
    pos0 = np.array(system.initial_position)
    i = int(np.argmin(np.abs(pos0[:, 0] - 0.4) + 10.0 * (pos0[:, 1].max() - pos0[:, 1])))
    dt = 2e-3
    speed = lift / (steps * dt)
    velocity = np.zeros_like(pos0)

    @jax.jit
    def drift(rho, offset, position, velocity, nbrs):
        nbrs, _ = system.neighbors.update(system.all_positions(position), nbrs)
        rates = system.density_rates(system.params, position, velocity, system.initial_density,
                                     nbrs.idx)
        drifted = rho + dt * rates.continuity[i]
        held, offset = ambient_spray(drifted, offset, rates.spray[i],
                                     dt * jnp.maximum(rates.refill[i], 0.0), system.params.rho0)
        return held, offset, rates.spray[i], nbrs

    nbrs = system.neighbors.allocate(system.all_positions(jnp.asarray(pos0)))
    rho, offset = jnp.asarray(float(system.initial_density[i])), jnp.asarray(0.0)
    position, was_spray = pos0.copy(), False
    for k in range(2 * steps):
        sign = 1.0 if k < steps else -1.0
        position[i, 1] += sign * speed * dt
        velocity[i, 1] = sign * speed
        rho, offset, spray, nbrs = drift(rho, offset if offset_kept else 0.0 * offset,
                                         jnp.asarray(position), jnp.asarray(velocity), nbrs)
        was_spray |= bool(spray)
    return float(system.initial_density[i]), float(rho), was_spray


def test_a_particle_that_leaves_the_surface_and_falls_back_rejoins_at_its_density():
    """Eq. (7) is d/dt sum_j m_j W_ij: a particle's continuity density is its kernel sum plus
    a constant, so carried out of the liquid and back it returns to its density. The hold at
    rho0 while it is spray must not change that: what it added is given back as the support
    refills. Forgetting it (the rule before the offset) leaves the particle compressed by
    what its support lost: by 0.53 rho0 here (measured; the Tait pressure of that is 18 B),
    as the droplets that stopped the pitch and large-surge stress scenes were. The path's
    integration error is O(dt): measured 11.7, 6 and 2.9 kg/m^3 with 200, 400 and 800 steps
    each way (0.75, 0.375, 0.19 mm), so 1 % of rho0 bounds it at 400."""
    start, end, was_spray = _detach_and_rejoin(offset_kept=True)
    assert was_spray                      # the path takes it out of reach: it was spray
    assert abs(end - start) < 0.01 * start
    start, end, _ = _detach_and_rejoin(offset_kept=False)
    assert end - start > 0.2 * start      # the old rule: compressed on its return


def test_the_spray_rule_gives_back_only_what_it_added_and_only_to_a_refill():
    rho0 = 1000.0
    drifted = jnp.array([950.0, 1030.0, 1030.0, 1030.0, 980.0])
    offset = jnp.array([0.0, 50.0, 50.0, 10.0, 5.0])
    spray = jnp.array([True, False, True, False, True])
    refill = jnp.array([0.0, 40.0, 0.0, 40.0, 10.0])   # the fluid neighbours' share (kg/m^3)
    held, left = ambient_spray(drifted, offset, spray, refill, rho0)
    # held at rho0, the 50 kg/m^3 it lifted kept; of a refill of 40, the 30 above rho0 given
    # back; a rise from the walls alone (refill 0) kept; only the 10 kg/m^3 it still holds
    # given back; below rho0 nothing given back and the hold's 20 added
    np.testing.assert_allclose(np.asarray(held), [1000.0, 1000.0, 1030.0, 1020.0, 1000.0])
    np.testing.assert_allclose(np.asarray(left), [50.0, 20.0, 50.0, 0.0, 25.0])


@pytest.mark.parametrize("ceiling", [False, True])
def test_spray_thrown_above_an_open_tank_flies_and_is_not_lost(ceiling):
    """A droplet thrown up out of the computational domain over an open tank (no neighbours:
    the body force alone) follows the ballistic path z0 + v t - g t^2 / 2 exactly (the
    leap-frog is exact for a constant acceleration) and is neither lost nor out of the domain
    by the health checks; beyond a ceiling (its wall contact off, else the contact turns it
    back into the tank) the same particle has left the domain through it (fatal)."""
    from jaxslosh.engine.program import case_inputs, make_simulation

    scene = make_scene(tank={"ceiling": ceiling}, numerics={
        "spray_ambient": True, "wall_contact": "none" if ceiling else "reflect"})
    sim = make_simulation(scene)
    inputs = case_inputs(scene, sim.system)
    ns = sim.system.neighbors
    top = float(ns.box[1] - ns.offset[1])
    pos, vel = np.array(inputs.position), np.array(inputs.velocity)
    i = int(np.argmax(pos[:, 1]))
    pos[i], vel[i] = [0.4, top + 0.05], [0.0, 3.0]
    inputs = dataclasses.replace(inputs, position=jnp.asarray(pos), velocity=jnp.asarray(vel))
    nbrs = ns.allocate(sim.all_positions(inputs, inputs.position))
    state = sim.init(inputs, nbrs)
    steps = 100

    def body(carry, _):
        s, nb = carry
        s, nb, _ = sim.step(inputs, s, nb)
        return (s, nb), None

    (final, _), _ = jax.jit(lambda c: jax.lax.scan(body, c, None, length=steps))((state, nbrs))
    t = steps * sim.system.dt
    g = scene.fluid.gravity
    np.testing.assert_allclose(np.asarray(final.position[i]),
                               [0.4, top + 0.05 + 3.0 * t - 0.5 * g * t * t], atol=1e-9)
    health = sim.health(inputs, final)
    lost = 1 if ceiling else 0
    assert int(health["left_domain"]) == lost and int(health["particles_lost"]) == lost
    assert bool(health["finite"]) and float(health["max_density_error"]) < 0.01
