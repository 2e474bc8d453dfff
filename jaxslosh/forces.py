"""SPH rates: Tait equation of state (16), continuity (7), momentum (8) with Monaghan's
artificial viscosity (9) and the optional Balsara switch.

The per-pair physics is written once, for rows i against their neighbour slots j (arrays of
shape (rows, K)); a padded slot (mask False) contributes exactly zero to every sum and to every
gradient. Units: positions m, velocities m/s, densities kg/m^3, pressures Pa, masses kg (per
metre of tank breadth, 2D), rates kg/m^3/s and m/s^2.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp

from jaxslosh.kernels import kernel_gradient

__all__ = ["SPHParams", "pressure_from_density", "density_from_pressure", "sound_speed_at",
           "velocity_gradients", "continuity_rate", "momentum_rate",
           "balsara_switch"]

GAMMA = 7.0  # Tait exponent, eq. (16)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class SPHParams:
    """Continuous parameters of the scheme (traced: differentiable and vmappable).

    h: smoothing length (m); rho0: reference density (kg/m^3); c0: sound speed (m/s);
    alpha, beta: artificial-viscosity coefficients of eq. (9) (dimensionless).
    ``balsara`` is static: it changes the traced program, not a value in it.
    """

    h: jax.Array
    rho0: jax.Array
    c0: jax.Array
    alpha: jax.Array
    beta: jax.Array
    balsara: bool = field(default=False, metadata=dict(static=True))

    @property
    def tait_b(self):
        """B = rho0 c0^2 / gamma (Pa), eq. (16)."""
        return self.rho0 * self.c0**2 / GAMMA


def pressure_from_density(rho, params: SPHParams):
    """Tait equation of state, eq. (16): p = B [(rho / rho0)^gamma - 1] (Pa)."""
    return params.tait_b * ((rho / params.rho0) ** GAMMA - 1.0)


def density_from_pressure(p, params: SPHParams):
    """Inverse of eq. (16): rho = rho0 (1 + p / B)^(1 / gamma) (kg/m^3)."""
    return params.rho0 * jnp.maximum(1.0 + p / params.tait_b, 1e-6) ** (1.0 / GAMMA)


def sound_speed_at(rho, params: SPHParams):
    """Local sound speed c = sqrt(dp/drho) = c0 (rho / rho0)^((gamma - 1) / 2) (m/s)."""
    return params.c0 * (rho / params.rho0) ** (0.5 * (GAMMA - 1.0))


def _pairs(pos_i, pos_j, mask):
    dr = pos_i[:, None, :] - pos_j
    r2 = jnp.sum(dr * dr, axis=-1)
    # Padded slots sit far away; zero them explicitly so nothing depends on the padding.
    dr = jnp.where(mask[..., None], dr, 0.0)
    r2 = jnp.where(mask, r2, 1e6)
    return dr, r2


def velocity_gradients(pos_i, vel_i, rho_i, pos_j, vel_j, m_j, mask, h):
    """SPH divergence and (2D scalar) curl of v at rows i (1/s), for the Balsara switch:
    div v_i = -(1/rho_i) sum_j m_j v_ij . grad W_ij,
    curl v_i = -(1/rho_i) sum_j m_j v_ij x grad W_ij.
    """
    dr, r2 = _pairs(pos_i, pos_j, mask)
    grad = kernel_gradient(dr, r2, h) * m_j[..., None]
    v_ij = vel_i[:, None, :] - vel_j
    div = -jnp.sum(v_ij[..., 0] * grad[..., 0] + v_ij[..., 1] * grad[..., 1], axis=1) / rho_i
    curl = -jnp.sum(v_ij[..., 0] * grad[..., 1] - v_ij[..., 1] * grad[..., 0], axis=1) / rho_i
    return div, curl


def continuity_rate(pos_i, vel_i, pos_j, vel_j, m_j, mask, h):
    """Density rate of rows i (kg/m^3/s), eq. (7): drho_i/dt = sum_j m_j v_ij . grad_i W_ij.

    Shapes: ``*_i`` (R, ...) for R rows, ``*_j`` (R, K, ...) for K neighbour slots, ``mask``
    (R, K) marks real neighbours (padded slots have m_j = 0 and contribute nothing).
    """
    dr, r2 = _pairs(pos_i, pos_j, mask)
    grad = kernel_gradient(dr, r2, h)
    v_ij = vel_i[:, None, :] - vel_j
    return jnp.sum(m_j * jnp.sum(v_ij * grad, axis=-1), axis=1)


def momentum_rate(pos_i, vel_i, rho_i, p_i, switch_i,
                  pos_j, vel_j, rho_j, p_j, m_j, switch_j, mask, params: SPHParams):
    """Pressure + artificial-viscosity acceleration of rows i (m/s^2), eqs. (8)-(9).

    dv_i/dt = -sum_j m_j (p_i / rho_i^2 + p_j / rho_j^2 + Pi_ij) grad_i W_ij, with Monaghan's
    Pi_ij on approaching pairs only (PHYSICS_NOTES s.1): mu_ij = h v_ij . r_ij / (r^2 + 0.01 h^2)
    <= 0, Pi_ij = (-alpha c_ij mu_ij + beta mu_ij^2) / rho_ij >= 0, optionally scaled by the mean
    Balsara factor of the pair (``switch_*``; ignored when params.balsara is False). The body
    force is added by the caller.
    """
    h = params.h
    dr, r2 = _pairs(pos_i, pos_j, mask)
    grad = kernel_gradient(dr, r2, h)                      # grad_i W_ij (1/m^3), (R, K, 2)
    v_ij = vel_i[:, None, :] - vel_j                       # (R, K, 2)
    v_dot_r = jnp.sum(v_ij * dr, axis=-1)
    mu = h * jnp.minimum(v_dot_r, 0.0) / (r2 + 0.01 * h * h)
    c_ij = 0.5 * (sound_speed_at(rho_i, params)[:, None] + sound_speed_at(rho_j, params))
    rho_ij = 0.5 * (rho_i[:, None] + rho_j)
    visc = (-params.alpha * c_ij * mu + params.beta * mu * mu) / rho_ij
    if params.balsara:
        visc = visc * 0.5 * (switch_i[:, None] + switch_j)
    coeff = m_j * (p_i[:, None] / rho_i[:, None] ** 2 + p_j / rho_j**2 + visc)
    return -jnp.sum(coeff[..., None] * grad, axis=1)


def balsara_switch(div, curl, c, h):
    """Balsara (1995) factor |div v| / (|div v| + |curl v| + 1e-4 c / h) (PHYSICS_NOTES s.1)."""
    a = jnp.abs(div)
    return a / (a + jnp.abs(curl) + 1e-4 * c / h)
