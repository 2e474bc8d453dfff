"""The energy budget of an SPH run: what the moving tank puts into the liquid, where it goes.

All energies are per metre of tank breadth (J/m), powers in W/m. The budget is kept in the
inertial (earth) frame, where it closes without fictitious forces. A tank-fixed point r is at
X = x_s e_x + z_s e_z + c + R(theta) (r - c) (:mod:`jaxslosh.motion`), so a fluid particle
with tank-frame velocity v has the inertial velocity and height

    U = xd_s e_x + zd_s e_z + R(theta) [v + thetad (-(z - c_z), x - c_x)]
    Z = z_s + c_z + sin(theta) (x - c_x) + cos(theta) (z - c_z)

Every SPH pair force (pressure, eq. 8, and artificial viscosity, eq. 9) acts along r_ij, and
the fluid-fluid ones are antisymmetric, so with F_iw the force of wall particle w on fluid
particle i the semi-discrete equations give exactly

    d/dt (KE + PE) = P_tank + P_pressure - D,
    KE = sum_i m_i |U_i|^2 / 2,  PE = sum_i m_i g Z_i,
    P_tank = sum_{i,w} F_iw . U_w = xd_s [R F_wall]_x + zd_s [R F_wall]_z + thetad M_wall
    P_pressure = sum_i m_i v_i . a_i^pressure,   D = -sum_i m_i v_i . a_i^viscous >= 0

(with the physical dissipation of :mod:`jaxslosh.sph.viscosity`: the boundary-layer drag
-gamma v is a wall force, in F_wall and the tank's work, with power gamma sum_i m_i |v_i|^2 in
D; the laminar pair forces add their power -(1/2) sum_ij m_i C_ij |v_ij|^2 to D; being
non-central they leave a small angular-momentum error in the residual under pitch),
with F_wall = sum_i m_i a_i^wall the total wall force on the liquid (tank frame) and
M_wall = sum_i m_i (r_i - c) x a_i^wall its moment about the rotation centre (central pair
forces: the moment arm of the wall particle equals that of the fluid particle). The work of
the pressure forces between fluid particles is stored as compression energy,

    EC = sum_i m_i e(rho_i),  e = int_rho0^rho p / rho'^2 drho'
       = (B / rho0) [eps^2 / (1 + eps) + eps^2 (15 + 20 eps + 15 eps^2 + 6 eps^3 + eps^4) / 6]

(Tait eq. 16, eps = rho / rho0 - 1, written without cancellation), while the pressure work
against the fixed wall particles is not (the wall particles' pressure, eq. 17, is
interpolated, not integrated). Two corrections of the density change EC without any force:
the density diffusion (delta-SPH, :func:`~jaxslosh.sph.forces.density_diffusion_rate`), which
smooths the density and so (EC being convex in rho) takes compression energy out of the
acoustic noise, and the spray rule (numerics.spray_ambient), which lifts a spray particle's
density to rho0 and so frees the energy its tension stored (e has its minimum 0 at rho0), and
gives that lift back as the droplet's support refills, taking out the compression its
rejoining would otherwise store (:func:`~jaxslosh.sph.forces.ambient_spray`).
Their shares of EC's change are booked at every step (both < 0 as a rule),

    W_diffusion = sum_steps dt sum_i m_i [(p / rho^2)(rho_i^n) + (p / rho^2)(rho_i^{n+1})] / 2 D_i
    W_spray     = sum_steps sum_i m_i [e(rho_i^{n+1}) - e(rho_i^{n+1,-})]

(D_i the diffusion's density rate, rho^{n+1,-} the drifted density before the spray rule), so

    residual = (KE + PE + EC)(t) - (KE + PE + EC)(0) - W_tank + D(t) - W_diffusion - W_spray
               - W_restart - W_contact - W_shifting

(W_restart: the change of EC when a run is resumed with another sound speed, the same
pressures at a lower compression, :meth:`~jaxslosh.sph.integrate.SPHSystem.with_sound_speed`;
0 for a run that keeps its c0. W_contact: the work of the walls' elastic contacts
(numerics.wall_contact, :func:`jaxslosh.sph.boundaries.wall_contact`), an impulsive wall
force outside the pair forces: sum over the contacts of the change of m (|U|^2 / 2 + g Z)
they make, at t^{n+1} with v^{n+1/2}; 0 in the tank frame, but the walls move;
W_shifting: the change of KE + PE the particle shifting makes by moving the particles
without a force, numerics.shifting, :func:`shifting_work`; 0 without) measures
the boundary treatment's energy error plus the time integration's, and stays small against
W_tank and KE in a healthy run. The time integration's alone is

    integration_error = (KE + PE)(t) - (KE + PE)(0) - W_tank - W_pressure + D(t) - W_contact
                        - W_shifting,

zero for the semi-discrete equations (the first identity above), so it isolates the leap-frog
error; residual - integration_error = EC(t) - EC(0) + W_pressure - W_diffusion - W_spray
- W_restart is
the energy exchanged with the wall-particle model (plus the density drift's own time error
and, with numerics.shifting, the pressure work of the arrangement the shifts make, which
the density does not follow: docs/models.md, "Particle shifting").
W_tank, W_pressure and D are integrated at every step (trapezoidal rule); the energies are
evaluated at the output times.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jaxslosh.motion import Motion
from jaxslosh.sph.forces import SPHParams, pressure_from_density

__all__ = ["EnergyTally", "PowerTerms", "ENERGY_SERIES", "power_terms", "energies",
           "compression_energy", "specific_compression_energy", "density_correction_work",
           "contact_work", "shifting_work"]

# The series a run with an energy budget writes under energy/ in results.h5 (J/m).
ENERGY_SERIES = ("kinetic", "potential", "compression", "tank_work", "dissipation",
                 "pressure_work", "diffusion_work", "spray_work", "restart_work", "contact_work",
                 "shifting_work", "residual", "integration_error")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class PowerTerms:
    """Powers at one step (W/m): tank on liquid, pressure forces, viscous dissipation (>= 0)."""

    tank: jax.Array
    pressure: jax.Array
    dissipation: jax.Array


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class EnergyTally:
    """Time integrals since t = 0 (J/m) and the powers at the current step (for the
    trapezoidal rule). Part of the :class:`~jaxslosh.sph.integrate.SPHState` of a run that keeps
    an energy budget. ``diffusion_work`` and ``spray_work`` are the compression energy the
    density diffusion and the spray rule have added (< 0: taken out), summed step by step
    (module docstring); ``restart_work`` what a change of the sound speed on resuming has
    (:meth:`~jaxslosh.sph.integrate.SPHSystem.with_sound_speed`; 0 otherwise);
    ``contact_work`` the work of the walls' contacts (:func:`contact_work`);
    ``shifting_work`` the liquid's energy change the particle shifting made
    (:func:`shifting_work`; 0 without)."""

    power: PowerTerms
    tank_work: jax.Array
    pressure_work: jax.Array
    dissipation: jax.Array
    diffusion_work: jax.Array
    spray_work: jax.Array
    restart_work: jax.Array
    contact_work: jax.Array
    shifting_work: jax.Array

    @staticmethod
    def start(power: PowerTerms) -> EnergyTally:
        zero = jnp.zeros_like(power.tank)
        return EnergyTally(power, zero, zero, zero, zero, zero, zero, zero, zero)

    def advance(self, power: PowerTerms, dt, diffusion_work=0.0,
                spray_work=0.0, contact_work=0.0, shifting_work=0.0) -> EnergyTally:
        """Add one step of length dt (s): the powers by the trapezoidal rule, and the step's
        ``diffusion_work`` and ``spray_work`` (J/m, :func:`density_correction_work`),
        ``contact_work`` (J/m, :func:`contact_work`) and ``shifting_work`` (J/m,
        :func:`shifting_work`)."""
        half = 0.5 * dt
        return EnergyTally(
            power,
            self.tank_work + half * (self.power.tank + power.tank),
            self.pressure_work + half * (self.power.pressure + power.pressure),
            self.dissipation + half * (self.power.dissipation + power.dissipation),
            self.diffusion_work + diffusion_work, self.spray_work + spray_work,
            self.restart_work, self.contact_work + contact_work,
            self.shifting_work + shifting_work)


def _pitch_state(motion: Motion, t):
    if motion.pitch is None:
        zero = jnp.zeros_like(t)
        return zero, zero
    theta, rate, _ = motion.pitch_kinematics(t)
    return theta, rate


def power_terms(motion: Motion, t, wall_force, wall_moment, pressure_power,
                dissipation) -> PowerTerms:
    """The powers (W/m) at time t (s): the tank's, xd_s [R F_wall]_x + zd_s [R F_wall]_z
    + thetad M_wall, from the
    total wall force on the liquid ``wall_force`` (2,) N/m and its moment about the rotation
    centre ``wall_moment`` (N m/m), both in the tank frame; the pressure power and the
    dissipation rate as given."""
    _, surge_velocity, _ = motion.surge_kinematics(t)
    theta, rate = _pitch_state(motion, t)
    cos, sin = jnp.cos(theta), jnp.sin(theta)
    tank = surge_velocity * (cos * wall_force[0] - sin * wall_force[1]) + rate * wall_moment
    if motion.heave is not None:
        _, heave_velocity, _ = motion.heave_kinematics(t)
        tank = tank + heave_velocity * (sin * wall_force[0] + cos * wall_force[1])
    return PowerTerms(tank=tank,
                      pressure=pressure_power, dissipation=dissipation)


def specific_compression_energy(density, params: SPHParams):
    """e(rho) = int_rho0^rho p / rho'^2 drho' (J/kg), the Tait internal energy per unit mass
    (module docstring; eq. 16), elementwise."""
    eps = density / params.rho0 - 1.0
    e2 = eps * eps
    poly = 15.0 + eps * (20.0 + eps * (15.0 + eps * (6.0 + eps)))
    return params.tait_b / params.rho0 * (e2 / (1.0 + eps) + e2 * poly / 6.0)


def compression_energy(density, mass, params: SPHParams):
    """EC = sum_i m_i e(rho_i) (J/m), the Tait internal energy (module docstring)."""
    return jnp.sum(mass * specific_compression_energy(density, params))


def density_correction_work(mass, density_before, density_drifted, density_after,
                            diffusion_rate, dt, params: SPHParams):
    """One step's (W_diffusion, W_spray) in J/m (module docstring): the compression energy
    the density diffusion added while the density drifted from ``density_before`` (rho^n) to
    ``density_drifted`` (rho^{n+1,-}) with the diffusion's share ``diffusion_rate`` (Nf,)
    kg/m^3/s of its rate (None: 0), by the trapezoidal rule in p / rho^2; and what the spray
    rule added by lifting ``density_drifted`` to ``density_after`` (None: no spray rule, 0),
    exactly, particle by particle (no difference of two large sums)."""
    diffusion = 0.0
    if diffusion_rate is not None:
        def work_per_density(rho):                         # p / rho^2 (J m^3/kg^2)
            return pressure_from_density(rho, params) / (rho * rho)

        mean = 0.5 * (work_per_density(density_before) + work_per_density(density_drifted))
        diffusion = dt * jnp.sum(mass * mean * diffusion_rate)
    spray = 0.0
    if density_after is not None:
        # Only where the rule changed the density: elsewhere the two evaluations of e would
        # differ by their float32 rounding (measured: +-1e-7 J/m per step, of either sign).
        lifted = density_after != density_drifted
        spray = jnp.sum(jnp.where(lifted, mass * (
            specific_compression_energy(density_after, params)
            - specific_compression_energy(density_drifted, params)), 0.0))
    return diffusion, spray


def energies(motion: Motion, t, position, velocity, density, mass, params: SPHParams):
    """(kinetic, potential, compression) energies (J/m) at time t, inertial frame."""
    inertial_x, inertial_z, height = _inertial(motion, t, position, velocity)
    kinetic = 0.5 * jnp.sum(mass * (inertial_x**2 + inertial_z**2))
    potential = motion.gravity * jnp.sum(mass * height)
    return kinetic, potential, compression_energy(density, mass, params)


def contact_work(motion: Motion, t, mass, before, after, contact):
    """The work (J/m) of one step's wall contacts: sum over the particles in ``contact``
    (Nf,) bool of m (|U|^2 / 2 + g Z) after the contact minus before, at time t (s) with the
    (position, velocity) pairs ``before`` and ``after`` (tank frame; module docstring),
    particle by particle (no difference of two large sums)."""
    return jnp.sum(jnp.where(contact, _mechanical_change(motion, t, mass, before, after), 0.0))


def shifting_work(motion: Motion, t, mass, before, after):
    """The change (J/m) of the liquid's kinetic and potential energy that one step's particle
    shifting made (:mod:`jaxslosh.sph.shifting`): sum_i m_i (|U|^2 / 2 + g Z) of the shifted
    (position, velocity) ``after`` minus that of ``before`` (each (Nf, 2)) at time t (s),
    particle by particle. The shift moves a particle without a force and carries its
    velocity with it (eq. S4); the compression energy its density correction changes is left
    in the residual, with the density drift's time error (module docstring)."""
    return jnp.sum(_mechanical_change(motion, t, mass, before, after))


def _mechanical_change(motion: Motion, t, mass, before, after):
    """m_i (|U|^2 / 2 + g Z) of the (position, velocity) ``after`` minus that of ``before``
    (tank frame, each (Nf, 2)) at time t (s), particle by particle (Nf,) in J/m: the work of
    a move made outside the pair forces (:func:`contact_work`, :func:`shifting_work`)."""
    def specific(position, velocity):          # J/kg
        ux, uz, height = _inertial(motion, t, position, velocity)
        return 0.5 * (ux * ux + uz * uz) + motion.gravity * height

    return mass * (specific(*after) - specific(*before))


def _inertial(motion: Motion, t, position, velocity):
    """(U_x, U_z, Z) of tank-frame (position, velocity) (Nf, 2) at time t: the inertial
    velocity (m/s) and height (m) of the module docstring."""
    _, surge_velocity, _ = motion.surge_kinematics(t)
    theta, rate = _pitch_state(motion, t)
    cos, sin = jnp.cos(theta), jnp.sin(theta)
    arm = position - jnp.asarray(motion.center, position.dtype)
    # tank-frame velocity plus the rotation's, then rotated into the inertial frame
    ux = velocity[:, 0] - rate * arm[:, 1]
    uz = velocity[:, 1] + rate * arm[:, 0]
    inertial_x = surge_velocity + cos * ux - sin * uz
    inertial_z = sin * ux + cos * uz
    height = motion.center[1] + sin * arm[:, 0] + cos * arm[:, 1]
    if motion.heave is not None:
        heave, heave_velocity, _ = motion.heave_kinematics(t)
        inertial_z = inertial_z + heave_velocity
        height = height + heave
    return inertial_x, inertial_z, height
