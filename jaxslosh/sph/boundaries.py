"""Tank walls: fixed wall particles and their pressure from the sensor interpolation of eq. (17).

Wall particles sit on the fluid lattice continued through the walls: layer k (k = 0, 1, ...)
of the left wall at x = -(k + 1/2) dx, and likewise for the right wall, the bottom and (if the
tank has one) the ceiling, with corners filled, so that the walls are at x = 0, x = l, z = 0 and
z = H exactly. The number of layers covers the kernel support 3h (PHYSICS_NOTES s.1).

Wall pressure (paper eq. 17, Gong & Liu's "sensor"): the pressure of wall particle B is the
average of the pressures of the fluid particles near it, each carried to B's position with the
hydrostatic correction of the tank-frame body force F, p_j + rho_j F . (r_B - r_j) (the paper's
P_j + rho g Delta d, generalised to the non-inertial frame). We weight the average with the
kernel W(r_Bj) instead of the paper's area bins: the same estimator with smooth weights, so the
wall pressure is differentiable and has no bin-edge noise.

    p_B = sum_j [p_j + rho_j F(r_B) . (r_B - r_j)] W_Bj / sum_j W_Bj,   p_B >= 0

A dry wall particle (no fluid within 3h) gets p_B = 0. The wall density follows from the
inverse Tait equation, and wall particles have zero velocity in the tank frame.

Wall contact (numerics.wall_contact = "reflect", :func:`wall_contact`): the wall particles
repel only through their interpolated pressure, which vanishes near a lone droplet at ambient
pressure, and inside the wall lattice the pressures of the wall particles around a fluid
particle balance. So a droplet or a thin jet striking a wall at several m/s can cross the wall
line and pass through the wall (the closed tank's ceiling and corners under impacts:
docs/reliability.md). The walls are impermeable: a fluid particle whose drift takes it across
a wall line is mirrored back across it, and its normal velocity (tank frame) turned inward,
an elastic contact,

    x -> -x, v_x -> |v_x|   (x < 0);    x -> 2 l - x, v_x -> -|v_x|   (x > l),

and likewise at z = 0 and, with a ceiling, z = H. The tangential velocity is kept. The
contact is an impulsive wall force that the pair forces do not carry: the energy budget books
its work (:mod:`jaxslosh.sph.energy`, ``contact_work``) and health/wall_contacts counts it.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxslosh.sph.forces import row_sums
from jaxslosh.sph.kernels import kernel_from_r2

__all__ = ["lattice_spacing", "wall_particles", "sensor_pressure", "wetted_wall_weight",
           "wall_contact", "across_wall_lines", "WETTED_SHARE", "WALL_CONTACTS"]

# numerics.wall_contact: "reflect" (impermeable walls, :func:`wall_contact`) or "none" (the
# paper: the wall particles' pressure alone keeps the liquid in).
WALL_CONTACTS = ("reflect", "none")

# A sensor support whose kernel sum is at least this share of a fully wetted wall's counts as
# wet (sensors.partial_wetting): the kernel sum of a settled, compressed or disordered wet wall
# scatters by a few per cent about the lattice's, and a wet reading must not be scaled by that.
WETTED_SHARE = 0.8


def lattice_spacing(length: float, depth: float, dx: float) -> tuple[float, float]:
    """Spacings (sx, sz) in m of the particle lattice: the nearest to dx that fit a whole number
    of particles along the tank length and across the still depth (|s - dx| / dx < 1 / n)."""
    return length / max(1, round(length / dx)), depth / max(1, round(depth / dx))


def wall_particles(length: float, height: float, spacing: tuple[float, float], layers: int,
                   ceiling: bool) -> np.ndarray:
    """Wall particle positions (Nw, 2) in m, tank frame.

    Side walls: columns x = -(k + 1/2) sx and l + (k + 1/2) sx, rows (j + 1/2) sz below H.
    Bottom: rows z = -(k + 1/2) sz across the whole width including the corners. Ceiling (if
    any): rows z = H + (k + 1/2) sz across the whole width.
    """
    sx, sz = spacing
    nx = int(round(length / sx))
    k = np.arange(layers) + 0.5
    rows = (np.arange(int(np.ceil(height / sz - 0.5))) + 0.5) * sz
    rows = rows[rows < height]
    cols_all = (np.arange(-layers, nx + layers) + 0.5) * sx
    left = np.stack(np.meshgrid(-k * sx, rows, indexing="ij"), -1).reshape(-1, 2)
    right = np.stack(np.meshgrid(length + k * sx, rows, indexing="ij"), -1).reshape(-1, 2)
    bottom = np.stack(np.meshgrid(cols_all, -k * sz, indexing="ij"), -1).reshape(-1, 2)
    parts = [bottom, left, right]
    if ceiling:
        parts.append(np.stack(np.meshgrid(cols_all, height + k * sz, indexing="ij"),
                              -1).reshape(-1, 2))
    return np.concatenate(parts, axis=0)


def sensor_pressure(points, force, pos_j, rho_j, p_j, mask, h, wetted_weight=None,
                    kernel: str = "gaussian_c1"):
    """Eq. (17) at points (R, 2): kernel-weighted, hydrostatically corrected fluid pressure (Pa).

    ``force`` is the tank-frame body force (R, 2) at the points (m/s^2); ``pos_j, rho_j, p_j``
    (R, K, ...) the fluid neighbours, ``mask`` (R, K) marks real fluid neighbours. Returns
    (pressure (R,), kernel sum (R,) in 1/m^2); pressure is 0 where no fluid is within 3h.

    With ``wetted_weight`` (1/m^2, :func:`wetted_wall_weight`) the sum is divided by
    max(sum_j W_Bj, WETTED_SHARE wetted_weight) instead of sum_j W_Bj: a point whose support
    is only partly wet reads the wetted share of the pressure (the dry part at ambient, 0), the
    way a transducer face reads the mean over its area, instead of the full pressure of
    whatever fluid is near (a lone droplet near a dry wall would otherwise read as a wet wall).
    A support at least WETTED_SHARE as full as a wetted wall's reads as eq. (17) does.
    """
    dx = points[:, None, 0] - pos_j[..., 0]                    # r_B - r_j (m), planar
    dz = points[:, None, 1] - pos_j[..., 1]
    r2 = jnp.where(mask, dx * dx + dz * dz, 1e6)
    w = jnp.where(mask, kernel_from_r2(r2, h, kernel), 0.0)
    carried = p_j + rho_j * (force[:, None, 0] * dx + force[:, None, 1] * dz)
    wsum, wp = row_sums(w, w * carried)
    norm = wsum if wetted_weight is None else jnp.maximum(wsum, WETTED_SHARE * wetted_weight)
    safe = jnp.where(norm > 0, norm, 1.0)
    p = jnp.where(wsum > 0, wp / safe, 0.0)
    return jnp.maximum(p, 0.0), wsum


def wetted_wall_weight(spacing: tuple[float, float], h, reach: float,
                       kernel: str = "gaussian_c1"):
    """sum_j W(r_Bj, h) (1/m^2) of the fluid lattice (``spacing`` (sx, sz) in m, particles at
    ((i + 1/2) sx, (k + 1/2) sz)) seen from a point B on a flat wall deep under the surface: a
    fully wetted half-space. ``reach`` (m, static) bounds the lattice taken (>= 3h)."""
    sx, sz = spacing
    ni, nk = int(np.ceil(reach / sx)) + 1, int(np.ceil(reach / sz)) + 1
    i = (np.arange(ni) + 0.5) * sx
    k = np.arange(-nk, nk) * sz + 0.5 * sz
    r2 = (i[:, None] ** 2 + k[None, :] ** 2).ravel()
    return jnp.sum(kernel_from_r2(jnp.asarray(r2, jnp.asarray(h).dtype), h, kernel))


def wall_contact(position, velocity, length: float, height: float, ceiling: bool):
    """The elastic contact of fluid particles with the tank's wall lines (module docstring).

    ``position`` (Nf, 2) m and ``velocity`` (Nf, 2) m/s in the tank frame, after the drift;
    ``length`` l, ``height`` H (m) and ``ceiling`` (static) the tank. Returns (position,
    velocity, contact): a particle across the line x = 0, x = l, z = 0 (or z = H with a
    ceiling) mirrored back across it, its velocity's component normal to that wall pointing
    inward, and ``contact`` (Nf,) bool the particles this changed. A particle inside the
    tank is returned bit for bit."""
    x, z = position[:, 0], position[:, 1]
    vx, vz = velocity[:, 0], velocity[:, 1]
    left, right, bottom, top = _crossings(position, length, height, ceiling)
    x = jnp.where(left, -x, jnp.where(right, 2.0 * length - x, x))
    vx = jnp.where(left, jnp.abs(vx), jnp.where(right, -jnp.abs(vx), vx))
    z = jnp.where(bottom, -z, jnp.where(top, 2.0 * height - z, z))
    vz = jnp.where(bottom, jnp.abs(vz), jnp.where(top, -jnp.abs(vz), vz))
    contact = left | right | bottom | top
    return jnp.stack([x, z], axis=-1), jnp.stack([vx, vz], axis=-1), contact


def across_wall_lines(position, length: float, height: float, ceiling: bool,
                      margin: tuple[float, float] = (0.0, 0.0)):
    """(Nf,) bool: the particles at ``position`` (Nf, 2) m, tank frame, across a wall line of
    the tank (x < 0, x > l, z < 0, and z > H with a ``ceiling``): those :func:`wall_contact`
    turns back. With ``margin`` (mx, mz) in m, across the lines moved that far out into the
    walls instead (x < -mx, x > l + mx, z < -mz, z > H + mz)."""
    left, right, bottom, top = _crossings(position, length, height, ceiling, margin)
    return left | right | bottom | top


def _crossings(position, length, height, ceiling, margin=(0.0, 0.0)):
    """(left, right, bottom, top) (Nf,) bool each: across x = -mx, x = l + mx, z = -mz,
    z = H + mz for ``margin`` (mx, mz) (no ceiling: top all False)."""
    x, z = position[:, 0], position[:, 1]
    mx, mz = margin
    bottom = z < -mz
    top = (z > height + mz) if ceiling else jnp.zeros_like(bottom)
    return x < -mx, x > length + mx, bottom, top
