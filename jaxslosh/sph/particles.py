"""Initial particle layout: the fluid lattice, its hydrostatic density, the impulsive-start
velocity, and the wall particles of a scene.

Fluid particles fill the lattice cells ((i + 1/2) sx, (k + 1/2) sz) of the still liquid, with
(sx, sz) the spacings nearest dx that fit the tank length and the depth. For an initial
surface z = eta(x) = d + a cos(n pi x / l) each column is stretched vertically by eta(x) / d.
A particle carries the volume of its (stretched) cell; its density is hydrostatic,
rho = rho0 (1 + rho0 g (eta(x) - z) / B)^(1/gamma) (inverse of eq. 16), and its mass
m = rho x volume, so the initial volume is exact and the pressure starts at rho0 g (eta - z).

Impulsive start. A motion whose velocity jumps at t = 0 (start = "sine" without a ramp, or a
phased "rest" start) gives the liquid an impulsive pressure that the tank-frame equations,
which only see accelerations, would miss. The liquid's inertial velocity just after the jump is
grad Phi, with Laplace's equation in the liquid, dPhi/dn = U . n on the walls (U the tank
velocity at t = 0+) and Phi = 0 on the free surface (zero impulsive pressure). The tank-frame
velocity is then v = grad Phi - U. We solve for Phi with a finite-volume Laplacian on the
particle lattice itself (scipy sparse direct solve), so each particle sits at a cell centre.
This is the same initial condition as the modal theory's zeta_n'(0+) = -P_n [x_s'(0+) + ...].
(With an initial surface perturbation the solve uses the still-water rectangle: exact for
a = 0, first order in a otherwise.)
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jaxslosh.motion import make_motion
from jaxslosh.runtime import float64
from jaxslosh.scene import Scene
from jaxslosh.sph.boundaries import lattice_spacing, wall_particles
from jaxslosh.sph.forces import GAMMA
from jaxslosh.sph.potential import solve_wall_potential

__all__ = ["FluidInit", "initial_fluid", "walls", "impulsive_velocity"]


class FluidInit(NamedTuple):
    position: np.ndarray   # (Nf, 2) m
    velocity: np.ndarray   # (Nf, 2) m/s
    density: np.ndarray    # (Nf,) kg/m^3
    mass: np.ndarray       # (Nf,) kg per m of breadth
    spacing: tuple[float, float]
    cells: np.ndarray      # (Nf, 2) int lattice indices (i, k)


def _surface(scene: Scene, x):
    d = scene.fluid.depth
    if scene.initial is None or scene.initial.surface_amplitude == 0.0:
        return np.full_like(x, d)
    n, a = scene.initial.surface_mode, scene.initial.surface_amplitude
    return d + a * np.cos(n * math.pi * x / scene.tank.length)


def initial_fluid(scene: Scene) -> FluidInit:
    """Fluid particles of a scene at t = 0 (tank frame, SI units)."""
    l, d = scene.tank.length, scene.fluid.depth
    sx, sz = lattice_spacing(l, d, scene.numerics.dx)
    nx, nz = int(round(l / sx)), int(round(d / sz))
    ii, kk = np.meshgrid(np.arange(nx), np.arange(nz), indexing="ij")
    cells = np.stack([ii.ravel(), kk.ravel()], axis=-1)
    x = (cells[:, 0] + 0.5) * sx
    # Each column is stretched to the initial surface eta(x): smooth for any amplitude, even
    # one far below a particle spacing.
    stretch = _surface(scene, x) / d
    z = (cells[:, 1] + 0.5) * sz * stretch
    pos = np.stack([x, z], axis=-1)
    rho0, g, c0 = scene.fluid.density, scene.fluid.gravity, scene.sound_speed
    tait_b = rho0 * c0**2 / GAMMA
    p = rho0 * g * (stretch * d - z)
    rho = rho0 * (1.0 + p / tait_b) ** (1.0 / GAMMA)
    mass = rho * sx * sz * stretch
    vel = impulsive_velocity(scene, pos, cells, (sx, sz))
    return FluidInit(pos, vel, rho, mass, (sx, sz), cells)


def walls(scene: Scene, spacing: tuple[float, float]) -> np.ndarray:
    """Wall particle positions (Nw, 2) for a scene."""
    return wall_particles(scene.tank.length, scene.tank.height, spacing, scene.wall_layers,
                          scene.tank.ceiling)


def _tank_velocity_at_start(scene: Scene):
    """(surge + heave velocity in tank axes (2,), pitch rate, centre) just after t = 0."""
    motion = make_motion(scene)
    with float64():     # the motion's exact derivatives at t = 0+ (autodiff), in float64
        t0 = jnp.asarray(0.0, jnp.float64)
        _, xs_dot, _ = motion.surge_kinematics(t0)
        _, zs_dot, _ = motion.heave_kinematics(t0)
        theta, rate, _ = motion.pitch_kinematics(t0)
    c, s = math.cos(float(theta)), math.sin(float(theta))
    u, w = float(xs_dot), float(zs_dot)
    return np.array([c * u + s * w, -s * u + c * w]), float(rate), np.asarray(motion.center)


def impulsive_velocity(scene: Scene, pos: np.ndarray, cells: np.ndarray,
                       spacing: tuple[float, float]) -> np.ndarray:
    """Tank-frame velocity (Nf, 2) just after an impulsive start (zeros if none)."""
    surge_u, rate, center = _tank_velocity_at_start(scene)
    if not np.any(surge_u) and rate == 0.0:
        return np.zeros_like(pos)

    def tank_velocity(x, z):
        # U(r) = surge velocity + rate * (-(z - zc), x - xc): rigid tank velocity, tank axes.
        return (surge_u[0] - rate * (z - center[1]), surge_u[1] + rate * (x - center[0]))

    nx = int(round(scene.tank.length / spacing[0]))
    _, grad = solve_wall_potential(cells, spacing, nx, tank_velocity)
    ux, uz = tank_velocity(pos[:, 0], pos[:, 1])
    return grad - np.stack([ux, uz], axis=-1)
