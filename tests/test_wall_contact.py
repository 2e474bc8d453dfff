"""The walls' elastic contact (numerics.wall_contact = "reflect", jaxslosh.sph.boundaries):
a fluid particle whose drift takes it across a wall line is mirrored back and its normal
velocity turned inward; nothing inside the tank is touched; the contact's work is booked in
the energy budget. Without it (the paper's walls, "none") a droplet at ambient pressure,
which the interpolated wall pressure of eq. (17) does not repel, goes through the wall."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import make_scene
from jaxslosh.sph.boundaries import wall_contact
from jaxslosh.sph.energy import contact_work
from jaxslosh.sph.integrate import make_system


def test_the_contact_mirrors_across_each_wall_line_and_turns_the_normal_velocity_inward():
    length, height = 1.0, 0.5
    position = jnp.array([[0.3, 0.2],      # inside: untouched
                          [-0.01, 0.2],    # left wall
                          [1.02, 0.1],     # right wall
                          [0.5, -0.03],    # bottom
                          [0.4, 0.52],     # ceiling
                          [1.01, 0.505]])  # the top-right corner: both
    velocity = jnp.array([[1.0, -2.0], [-3.0, 0.5], [2.0, 1.0], [0.2, -4.0], [0.1, 5.0],
                          [6.0, 7.0]])
    pos, vel, contact = wall_contact(position, velocity, length, height, ceiling=True)
    np.testing.assert_allclose(np.asarray(pos), [[0.3, 0.2], [0.01, 0.2], [0.98, 0.1],
                                                 [0.5, 0.03], [0.4, 0.48], [0.99, 0.495]],
                               atol=1e-15)
    np.testing.assert_allclose(np.asarray(vel), [[1.0, -2.0], [3.0, 0.5], [-2.0, 1.0],
                                                 [0.2, 4.0], [0.1, -5.0], [-6.0, -7.0]])
    assert np.asarray(contact).tolist() == [False, True, True, True, True, True]
    # the inside particle bit for bit; an open tank has no ceiling to reflect from
    assert np.asarray(pos)[0].tobytes() == np.asarray(position)[0].tobytes()
    _, vel_open, contact_open = wall_contact(position, velocity, length, height, ceiling=False)
    assert not bool(contact_open[4]) and float(vel_open[4, 1]) == 5.0
    # a particle already moving inward keeps its normal velocity (no second flip)
    _, vel_in, _ = wall_contact(jnp.array([[-0.01, 0.2]]), jnp.array([[2.0, 0.0]]), length,
                                height, ceiling=True)
    assert float(vel_in[0, 0]) == 2.0


def test_the_contact_work_is_the_moving_walls_work_on_the_particle():
    """Surged tank, tank velocity xd_s: a particle at (-e, z) with tank-frame velocity
    (-u, 0) turned to (u, 0) at (e, z) gains (1/2) m [(xd_s + u)^2 - (xd_s - u)^2]
    = 2 m xd_s u of kinetic energy in the earth frame, and no potential energy."""
    system = make_system(make_scene(surge={"amplitude": 0.05, "frequency": 5.0}))
    motion, t = system.motion, jnp.asarray(0.1, system.dtype)
    _, surge_velocity, _ = motion.surge_kinematics(t)
    mass, u = jnp.array([0.4, 0.7]), 2.5
    before = (jnp.array([[-1e-3, 0.1], [0.3, 0.1]]), jnp.array([[-u, 0.0], [-u, 0.0]]))
    after = (jnp.array([[1e-3, 0.1], [0.3, 0.1]]), jnp.array([[u, 0.0], [-u, 0.0]]))
    work = contact_work(motion, t, mass, before, after, jnp.array([True, False]))
    assert abs(float(surge_velocity)) > 0.05
    np.testing.assert_allclose(float(work), 2.0 * 0.4 * float(surge_velocity) * u, rtol=1e-12)


def _droplet_in_the_corner(contact: str, steps: int = 200):
    """The small closed test tank (l = 0.8 m, H = 0.6 m, dx = 0.025 m, at rest) with one
    top-row particle moved across the top-right corner's wall lines by 0.45 dx each, at rho0,
    drifting outward at (2, 2) m/s: where the 8 deg pitch stress scene's escaping droplet was
    found (docs/reliability.md). Returns (system, initial state, the droplet's index, its
    positions after each step (steps, 2), final state)."""
    scene = make_scene(tank={"ceiling": True}, numerics={"wall_contact": contact},
                       run={"energy_budget": True})
    system = make_system(scene)
    pos = np.array(system.initial_position)
    vel = np.zeros_like(pos)
    rho = np.array(system.initial_density)
    i = int(np.argmax(pos[:, 1]))
    dx = system.spacing[0]
    pos[i] = [scene.tank.length + 0.45 * dx, scene.tank.height + 0.45 * dx]
    vel[i] = [2.0, 2.0]
    rho[i] = float(system.params.rho0)
    system = dataclasses.replace(system, initial_position=jnp.asarray(pos),
                                 initial_velocity=jnp.asarray(vel),
                                 initial_density=jnp.asarray(rho))
    state, nbrs = system.init()

    def body(carry, _):
        s, nb = carry
        s, nb, _ = system.step(s, nb)
        return (s, nb), s.position[i]

    (final, _), path = jax.jit(lambda c: jax.lax.scan(body, c, None, length=steps))(
        (state, nbrs))
    return system, state, i, np.asarray(path), final


@pytest.fixture(scope="module")
def corner():
    from jaxslosh.runtime import float64

    with float64():
        return {contact: _droplet_in_the_corner(contact) for contact in ("reflect", "none")}


def test_a_droplet_in_the_corners_wall_particles_is_turned_back_into_the_tank(corner):
    system, _, _, path, final = corner["reflect"]
    tank = system.scene.tank
    assert (path[:, 0] <= tank.length).all() and (path[:, 1] <= tank.height).all()
    assert (path >= 0.0).all()
    assert int(final.wall_contacts) == 1        # turned back once, and it does not come back
    # without the contact nothing turns it back: eq. (17) gives the wall particles around a
    # droplet at ambient pressure no pressure, and it drifts on through the wall lattice
    system_none, _, _, path_none, final_none = corner["none"]
    assert (path_none[:, 0] > tank.length).all()            # never back across the line
    assert path_none[-1, 0] - tank.length > 1.4 * system.spacing[0]   # out past layer 1
    assert final_none.wall_contacts is None


def test_the_contact_is_elastic_and_booked_in_the_energy_budget(corner):
    """In a tank at rest the earth frame is the tank frame: the contact keeps |v| and moves
    the droplet from its free drift z to 2 H - z, so its work is m g (2 H - 2 z)."""
    system, start, i, _, final = corner["reflect"]
    v_half, free = system.free_drift(start)
    v_after, after = system.drift(start)
    np.testing.assert_allclose(np.linalg.norm(np.asarray(v_after[i])),
                               np.linalg.norm(np.asarray(v_half[i])), rtol=1e-14)
    height = system.scene.tank.height
    expected = float(system.fluid_mass[i]) * system.motion.gravity * 2.0 * (
        height - float(free[i, 1]))
    assert expected < 0.0
    np.testing.assert_allclose(float(final.energy.contact_work), expected, rtol=1e-10)
    assert float(corner["none"][4].energy.contact_work) == 0.0
