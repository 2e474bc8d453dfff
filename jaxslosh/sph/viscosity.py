"""Physical dissipation: laminar viscosity between fluid particles, an optional eddy
viscosity for the flow the particles cannot resolve, and the damping of the wall boundary
layers that a 2D particle model cannot resolve.

Laminar viscosity (Morris, Fox & Zhu 1997, their eq. 8, with mu = rho nu):

    (dv_i/dt)_lam = sum_j m_j nu (rho_i + rho_j) / (rho_i rho_j)
                    * (r_ij . grad_i W_ij) / (|r_ij|^2 + 0.01 h^2) * v_ij
                  = sum_j C_ij v_ij,   C_ij = m_j nu (rho_i + rho_j) / (rho_i rho_j)
                                              * F_ij r_ij^2 / (r_ij^2 + 0.01 h^2) <= 0

(F_ij as in :class:`~jaxslosh.sph.forces.PairGeometry`, grad_i W_ij = F_ij r_ij; nu the
kinematic viscosity in m^2/s). It approximates nu laplacian(v) for rho ~ rho0, conserves
linear momentum (m_i C_ij is symmetric, v_ij antisymmetric) and dissipates
D = -(1/2) sum_ij m_i C_ij |v_ij|^2 >= 0 (W/m). It acts between fluid particles only: the
walls are free-slip for it. At water's nu the wall boundary layers are sqrt(2 nu / omega) ~ 1 mm
thick, far below any particle spacing a sloshing run can afford, so they are modelled instead
(below), not resolved.

Eddy viscosity (numerics.eddy_viscosity = "smagorinsky"; the sub-particle-scale model of
Gotoh et al. 2001 and Dalrymple & Rogers 2006, as in Di Mascio et al. 2017's delta-LES-SPH):
each fluid particle gets the Smagorinsky viscosity of its resolved strain rate,

    nu_t,i = (C_s Delta)^2 |S_i|,   |S| = sqrt(2 S_ab S_ab),   S = (grad v + grad v^T) / 2  (E1)
    (grad v)_i = B_i M_i^-1,  B_i = sum_j (v_j - v_i) (x) (r_j - r_i) (-F_ij) V_j,
                              M_i = sum_j (r_j - r_i) (x) (r_j - r_i) (-F_ij) V_j          (E2)

(C_s the Smagorinsky constant, 0.12 in DualSPHysics; Delta the particle spacing, m; nu_t in
m^2/s), and the laminar pair term above takes the particles' total viscosities,

    C_ij = m_j (rho_i nu_i + rho_j nu_j) / (rho_i rho_j) * F_ij r_ij^2 / (r_ij^2 + 0.01 h^2),
    nu_i = nu [with numerics.laminar_viscosity] + nu_t,i                                   (E3)

(Morris et al. 1997's form for a variable viscosity mu = rho nu). m_i C_ij is still
symmetric, so the term conserves momentum and dissipates D >= 0, booked with the laminar
term's in the energy budget. Its dissipation per unit area is about rho nu_t |S|^2 = rho
(C_s Delta)^2 |S|^3 (W/m^2): it falls on the sheared, violent parts of a flow (an impact, a breaking
front, a jet) and hardly on a slow swing. Rigid motion (translation, rotation) has S = 0 and
is not damped; the renormalised gradient (E2, over fluid neighbours j, V_j = m_j / rho_j;
Randles & Libersky 1996) makes that hold at the free surface and the walls as well, where a
plain kernel sum is truncated (spray, too sparse to renormalise, gets nu_t = 0). The walls
are free-slip for it, as for the laminar term. It is a resolution model: nu_t -> 0 as
Delta -> 0. The time step is not reduced for it: the explicit limit
0.125 h^2 / nu_t holds while |S| < 0.125 h^2 / (dt (C_s Delta)^2), about 10^5 1/s at the
default cfl.

Boundary-layer damping (PHYSICS_NOTES s.3; Keulegan 1959, Miles 1967): the laminar Stokes
layers on the bottom, on the end walls and, for a tank of breadth b, on the front and back
walls damp sloshing mode n at the ratio

    xi_n = sqrt(nu / (2 omega_n)) [ k_n / sinh(2 k_n d)
                                    + (1 - 2 k_n d / sinh(2 k_n d)) / l + 1 / b ]      (s.3)

(k_n = n pi / l, omega_n^2 = g k_n tanh(k_n d); drop 1/b for a 2D flow between free-slip
side walls). jaxslosh applies the rate of one mode m (``[damping] mode``, default 1) as a
linear drag on the tank-frame velocity of every fluid particle,

    (dv_i/dt)_bl = -gamma v_i,   gamma = 2 xi_m omega_m = sqrt(2 nu omega_m) (G_m + 1/b),

so that mode m's amplitude decays as exp(-xi_m omega_m t) exactly as in the modal tier with
damping ratio xi_m (a drag -gamma v on an oscillator decays its amplitude at gamma / 2). The
rate depends on nu, b and the mode only, never on dx. Other modes get the same gamma (their
own xi_n omega_n differs by a factor sqrt(omega_n / omega_m) (G_n + 1/b) / (G_m + 1/b)): the
model is exact for the mode that dominates the response and an estimate for the rest. The
drag is a force of the walls on the liquid: the energy budget counts it in the tank's work and
its power gamma sum_i m_i |v_i|^2 in the dissipation.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from jaxslosh.scene import natural_frequency
from jaxslosh.sph.forces import PairGeometry, SPHParams, renormalized_velocity_gradient

__all__ = ["laminar_coefficients", "strain_rate", "eddy_viscosity", "boundary_layer_geometry",
           "boundary_layer_damping_ratio", "boundary_layer_rate"]


def laminar_coefficients(pairs: PairGeometry, rho_i, rho_j, m_j, fluid_j, params: SPHParams,
                         nu_i=None, nu_j=None):
    """C_ij (R, K) in 1/s of the laminar term (module docstring): (dv_i/dt)_lam =
    sum_j C_ij v_ij. ``fluid_j`` (R, K) marks fluid neighbours (wall pairs contribute 0).
    ``nu_i`` (R,) and ``nu_j`` (R, K) are the particles' total viscosities of eq. (E3) in
    m^2/s (default: params.nu for both)."""
    h2 = params.h * params.h
    ratio = pairs.r2 / (pairs.r2 + 0.01 * h2)
    if nu_i is None:
        mu = params.nu * (rho_i[:, None] + rho_j) / (rho_i[:, None] * rho_j)
    else:
        mu = (rho_i[:, None] * nu_i[:, None] + rho_j * nu_j) / (rho_i[:, None] * rho_j)
    return jnp.where(fluid_j, m_j * mu * pairs.grad_factor * ratio, 0.0)


def strain_rate(pairs: PairGeometry, volume_j, fluid_j):
    """|S_i| = sqrt(2 S_ab S_ab) (R,) in 1/s, eqs. (E1)-(E2), of rows i from their fluid
    neighbours (``fluid_j`` (R, K); ``volume_j`` (R, K) their volumes m_j / rho_j in m^2),
    with the renormalised velocity gradient (E2), exact for linear fields at the free surface
    and the walls too; 0 for spray (support too sparse to renormalise). Its derivative is
    finite at S = 0 (taken as 0 there)."""
    (g_xx, g_xz, g_zx, g_zz), _ = renormalized_velocity_gradient(pairs, volume_j, fluid_j)
    s_xz = 0.5 * (g_xz + g_zx)
    square = 2.0 * (g_xx * g_xx + g_zz * g_zz + 2.0 * s_xz * s_xz)
    positive = square > 0.0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, square, 1.0)), 0.0)


def eddy_viscosity(pairs: PairGeometry, volume_j, fluid_j, params: SPHParams):
    """nu_t,i = (C_s Delta)^2 |S_i| (R,) in m^2/s, eq. (E1), with C_s = params.smagorinsky and
    Delta = params.filter_width (m)."""
    length = params.smagorinsky * params.filter_width
    return length * length * strain_rate(pairs, volume_j, fluid_j)


def boundary_layer_geometry(mode: int, length: float, depth: float, gravity: float
                            ) -> tuple[float, float]:
    """(omega_n in rad/s, G_n in 1/m) of mode n for the ratio of PHYSICS_NOTES s.3:
    G_n = k_n / sinh(2 k_n d) + (1 - 2 k_n d / sinh(2 k_n d)) / l (bottom and end walls)."""
    k = mode * math.pi / length
    s = math.sinh(2.0 * k * depth)
    return (natural_frequency(mode, length, depth, gravity),
            k / s + (1.0 - 2.0 * k * depth / s) / length)


def boundary_layer_damping_ratio(nu, omega, geometry, breadth=None):
    """xi_n = sqrt(nu / (2 omega_n)) (G_n + 1/b) (dimensionless; PHYSICS_NOTES s.3).
    ``nu`` m^2/s, ``omega`` rad/s, ``geometry`` G_n in 1/m, ``breadth`` b in m or None (2D)."""
    walls = geometry if breadth is None else geometry + 1.0 / breadth
    return (nu / (2.0 * omega)) ** 0.5 * walls


def boundary_layer_rate(params: SPHParams):
    """gamma = 2 xi_m omega_m (1/s) of the drag -gamma v, from the traced nu and breadth and
    the static (omega_m, G_m, side walls) of ``params.boundary_layer``; 0 when it is None."""
    if params.boundary_layer is None:
        return 0.0
    omega, geometry, side_walls = params.boundary_layer
    breadth = params.breadth if side_walls else None
    return 2.0 * omega * boundary_layer_damping_ratio(params.nu, omega, geometry, breadth)
