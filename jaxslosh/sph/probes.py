"""Wave probes and pressure sensors, measured from the fluid particles.

Wave probe (a vertical line fixed to the tank at x = x_p). Along it we sample the fluid
fraction at points z_k spaced dx/4 from the bottom to the top of the tank,

    phi(z_k) = sum_j V_j W(r_k - r_j) / int_tank W(r_k - r') dr',     V_j = m_j / rho_j,

where the denominator is the part of the kernel that lies inside the tank (so phi = 1 in the
bulk, also next to the walls and the bottom, and 1/2 on a flat free surface). The free surface
crossing z_s is the first crossing of phi = 1/2 going up from the bottom, located by linear
interpolation between samples. Droplets and splash above the connected column, and liquid
stuck to the ceiling, are not counted; a single stray particle cannot move the reading
(unlike "the highest particle"). Three readings of the elevation (``probes.method``), each
measured along the tank's own vertical as a probe fixed to the tank would, in m:

- ``"mass"`` (the default): the surface of the incompressible liquid that has the same mass
  under the probe, eta = H - l^-1 sum_j m_j / rho0 with H the column height below read with
  V_j = m_j / rho0 (the still level is the mean column, so a tank at rest reads 0 whatever its
  sound speed). A weakly compressible liquid's column is shorter under a crest than the
  incompressible liquid's by int dp / (rho0 c0^2) dz: for a standing wave of wavenumber k,
  eta g tanh(k d) / (k c0^2), 0.73 % for mode 1 of configs/small_amplitude.toml at c0 =
  24.3 m/s (measured: 0.75 %, docs/models.md "The probe that reads the arrangement"). That
  is the artificial sound speed's error, not water's, and this reading leaves it out.
- ``"column"``: the height of the weakly compressible column itself (V_j = m_j / rho_j),

      H = sum_k dz sum_j V_j W(r_k - r_j) / N_x(x_p)  ~  sum_j V_j W_1(x_p - x_j) / N_x(x_p),

  the sum over samples z_k from R = (support + 1/4 dx) below the bottom to R above z_s (so
  every particle of the connected column is counted whole, and nothing further above), W_1
  the kernel's marginal int W dz, and N_x(x_p) = sx sum_i W_1(x_p - x_i) over the initial
  lattice's columns x_i, the particles' own quadrature of int_0^l W_1(x_p - x') dx' (so the
  lattice at rest reads d to round-off up to the walls). eta = H - d. Both this and "mass"
  read the particles' volume or mass, not their arrangement: as the still tank's lattice
  gives way the crossing reading rises by 0.1 mm = 0.007 dx at dx 0.015 while the liquid's
  centre of mass does not move; this reading moves by 0.007 mm.
- ``"crossing"``: z_s - d itself (the only reading until 2026-12-24): where the
  smoothed fraction is 1/2, as a wire gauge sees the first dry point. It depends on how the
  top particles are arranged at the level of 0.01 dx, and reads the lattice at rest up to
  0.5 mm off within the kernel's reach of a side wall.

All three are differentiable in the particle positions almost everywhere.

Pressure sensor: eq. (17) at the sensor point (see :mod:`jaxslosh.sph.boundaries`), from all fluid
particles within 3h; 0 Pa when dry. A transducer of face diameter D (``sensors.face``) reads
the pressure averaged over its circular face. In 2D the pressure varies only along the wall, so
the face average is int p(s) w(s) ds / int w ds with the chord weight w(s) = sqrt(1 - (2s/D)^2)
(s along the wall from the centre): Gauss-Chebyshev quadrature of the second kind,

    s_k = (D / 2) cos(k pi / (n + 1)),  w_k ~ sin^2(k pi / (n + 1)),  k = 1..n   (n = FACE_NODES)

exact for p polynomial of degree <= 2n - 1 in s (so a linear field reads its centre value).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from jaxslosh.motion import body_force
from jaxslosh.scene import PROBE_METHODS
from jaxslosh.sph.boundaries import lattice_spacing, sensor_pressure
from jaxslosh.sph.kernels import kernel_from_r2, support

__all__ = ["ProbeGeometry", "make_probes", "probe_elevation", "sensor_readings", "face_nodes",
           "FACE_NODES", "centre_of_mass"]

FACE_NODES = 5   # quadrature nodes across a transducer face


@dataclass(frozen=True)
class ProbeGeometry:
    """Static sampling points of the wave probes."""

    x: np.ndarray            # (P,) probe positions (m)
    z: np.ndarray            # (M,) sample heights (m)
    norm: np.ndarray         # (P, M) kernel integral inside the tank at each sample point
    depth: float
    h: float
    kernel: str = "gaussian_c1"   # jaxslosh.sph.kernels.KERNELS
    method: str = "mass"          # "mass", "column" or "crossing" (module docstring)
    z_below: np.ndarray | None = None   # (B,) samples below the bottom (m, < 0): "column"
    norm_x: np.ndarray | None = None    # (P,) N_x(x_p): the marginal's share inside [0, l]
    reach: float = 0.0            # R (m): how far the column sum reaches past z_s
    length: float = 0.0           # l (m): "mass" reads the still level as sum_j V_j / l


def _kernel_np(r2, h, kernel):
    return np.asarray(kernel_from_r2(np.asarray(r2), h, kernel))


def _kernel_inside(xp: float, z: np.ndarray, h: float, length: float, top: float,
                   kernel: str, bottom: float = 0.0) -> np.ndarray:
    """int over the tank [0, l] x [bottom, top] of W(r_k - r') dr' for points (xp, z_k)
    (bottom = -inf, top = inf: the share of the kernel between the side walls)."""
    n = 121
    reach = support(kernel) * h
    s = np.linspace(-reach, reach, n)
    ds = s[1] - s[0]
    wts = np.full(n, ds)
    wts[0] = wts[-1] = 0.5 * ds  # trapezoid
    qx, qz = np.meshgrid(s, s, indexing="ij")
    w = _kernel_np(qx**2 + qz**2, h, kernel) * wts[:, None] * wts[None, :]
    inside_x = ((xp + qx) >= 0) & ((xp + qx) <= length)
    full = w.sum()
    out = np.empty(len(z))
    for k, zk in enumerate(z):
        inside = inside_x & ((zk + qz) >= bottom) & ((zk + qz) <= top)
        out[k] = (w * inside).sum() / full  # fraction of the (normalised) kernel inside
    return out


def _marginal(s: np.ndarray, h: float, kernel: str) -> np.ndarray:
    """The kernel's marginal W_1(s) = int W(sqrt(s^2 + t^2)) dt (1/m), by the trapezoid rule
    over 2 x 400 intervals of its support."""
    reach = support(kernel) * h
    t = np.linspace(-reach, reach, 801)
    w = _kernel_np(s[..., None] ** 2 + t**2, h, kernel)
    return (w.sum(axis=-1) - 0.5 * (w[..., 0] + w[..., -1])) * (t[1] - t[0])


def make_probes(x, length: float, height: float, depth: float, dx: float, h: float,
                kernel: str = "gaussian_c1", method: str = "mass") -> ProbeGeometry:
    """Sampling geometry for probes at positions ``x`` (m from the left wall), read by
    ``method`` ("mass", "column" or "crossing", module docstring)."""
    if method not in PROBE_METHODS:
        raise ValueError(f"probes.method = {method!r}: use one of {', '.join(PROBE_METHODS)}")
    x = np.asarray(x, float)
    dz = 0.25 * dx
    z = (np.arange(int(np.ceil(height / dz))) + 0.5) * dz
    z = z[z < height]
    norm = np.stack([_kernel_inside(xp, z, h, length, height, kernel) for xp in x]) if len(x) else \
        np.zeros((0, len(z)))
    reach = support(kernel) * h + dz
    if method == "crossing":
        return ProbeGeometry(x=x, z=z, norm=norm, depth=depth, h=h, kernel=kernel,
                             method=method, reach=reach)
    z_below = -(np.arange(int(np.ceil(reach / dz))) + 0.5) * dz       # the same grid, below 0
    # N_x as the initial lattice's columns x_i = (i + 1/2) sx see it: sx sum_i W_1(x_p - x_i),
    # the same quadrature of int_0^l W_1 dx' that the particles make, so a probe reads the
    # lattice at rest as d to round-off also within the kernel's reach of a side wall (the
    # integral itself would be off by O(sx^2 W_1') there: 0.7 mm at x = 0.05 m, dx 0.02)
    sx = lattice_spacing(length, depth, dx)[0]
    columns = (np.arange(int(round(length / sx))) + 0.5) * sx
    norm_x = sx * _marginal(x[:, None] - columns[None, :], h, kernel).sum(axis=1)
    return ProbeGeometry(x=x, z=z, norm=norm, depth=depth, h=h, kernel=kernel, method=method,
                         z_below=z_below, norm_x=norm_x, reach=reach, length=length)


def probe_elevation(geom: ProbeGeometry, position, mass, density, rho0):
    """Free-surface elevation (P,) in m relative to the still level, at each probe, from the
    fluid particles' positions (N, 2), masses (N,) and densities (N,): the reading sums the
    volumes V_j = m_j / rho_j ("column", "crossing") or m_j / rho0 ("mass", the incompressible
    liquid of the same mass; module docstring)."""
    if len(geom.x) == 0:
        return jnp.zeros((0,), position.dtype)
    volume = mass / (rho0 if geom.method == "mass" else density)
    dtype = position.dtype
    xs = jnp.asarray(geom.x, dtype)
    zs = jnp.asarray(geom.z, dtype)
    dx2 = (position[None, :, 0] - xs[:, None]) ** 2                      # (P, N)
    dz2 = (position[None, :, 1] - zs[:, None]) ** 2                      # (M, N)
    r2 = dx2[:, None, :] + dz2[None, :, :]                               # (P, M, N)
    summed = jnp.sum(kernel_from_r2(r2, geom.h, geom.kernel) * volume, axis=-1)   # (P, M)
    phi = summed / jnp.asarray(geom.norm, dtype)
    below = phi < 0.5
    m = len(geom.z)
    any_below = jnp.any(below, axis=1)
    k = jnp.where(any_below, jnp.argmax(below, axis=1), m - 1)           # first sample < 1/2
    km1 = jnp.maximum(k - 1, 0)
    take = lambda a, i: jnp.take_along_axis(a, i[:, None], axis=1)[:, 0]  # noqa: E731
    phi_lo, phi_hi = take(phi, km1), take(phi, k)
    z_lo, dz = zs[km1], zs[1] - zs[0]
    frac = jnp.clip((phi_lo - 0.5) / jnp.where(phi_lo - phi_hi > 0, phi_lo - phi_hi, 1.0),
                    0.0, 1.0)
    surface = jnp.where(k == 0, 0.0, z_lo + frac * dz)
    surface = jnp.where(any_below, surface, zs[-1])
    if geom.method == "crossing":
        return surface - geom.depth
    # "column" and "mass": H = sum_k dz sum_j V_j W(r_k - r_j) / N_x, the samples below the bottom
    # included and those more than R above the crossing left out (module docstring)
    counted = zs[None, :] <= surface[:, None] + geom.reach
    below = jnp.asarray(geom.z_below, dtype)
    r2_below = dx2[:, None, :] + (position[None, :, 1] - below[:, None]) ** 2      # (P, B, N)
    under = jnp.sum(kernel_from_r2(r2_below, geom.h, geom.kernel) * volume, axis=(-2, -1))
    column = dz * (jnp.sum(jnp.where(counted, summed, 0.0), axis=1) + under)
    still = jnp.sum(volume) / geom.length if geom.method == "mass" else geom.depth
    return column / jnp.asarray(geom.norm_x, dtype) - still


def centre_of_mass(position, mass):
    """The fluid's centre of mass (2,) in m, tank frame: sum_j m_j r_j / sum_j m_j over the
    fluid particles (spray included: it is still the tank's liquid).

    It measures the surface without a probe. For an incompressible liquid of still depth d
    under a surface eta(x), exactly (mass conservation, int eta dx = 0),

        x_c - l / 2 = (1 / (l d)) int_0^l (x - l / 2) eta dx,
        z_c - d / 2 = (1 / (2 l d)) int_0^l eta^2 dx,

    so x_c weighs the odd modes by 1 / n^2 (mode 1 dominates), and M x_c'' is the sloshing
    part of the horizontal force on the tank (N per m of breadth)."""
    total = jnp.sum(mass)
    return jnp.sum(mass[:, None] * position, axis=0) / total


def face_nodes(positions, face: float, side, n: int = FACE_NODES
               ) -> tuple[np.ndarray, np.ndarray]:
    """(points (S, n, 2) m, weights (n,) summing to 1) of the face quadrature (module
    docstring) of sensors at ``positions`` (S, 2): along z for those on a side wall (``side``
    (S,) bool, :func:`jaxslosh.scene.on_side_wall`), along x on the bottom or the ceiling.
    ``face`` = 0 gives the points themselves (n = 1)."""
    pos = np.asarray(positions, float).reshape(-1, 2)
    if face <= 0:
        return pos[:, None, :], np.ones(1)
    k = np.arange(1, n + 1)
    s = 0.5 * face * np.cos(k * np.pi / (n + 1))
    w = np.sin(k * np.pi / (n + 1)) ** 2
    side = np.asarray(side, bool).reshape(-1)
    along = np.where(side[:, None], np.array([0.0, 1.0]), np.array([1.0, 0.0]))   # (S, 2)
    return pos[:, None, :] + s[None, :, None] * along[:, None, :], w / w.sum()


def sensor_readings(points, motion, time, position, density, pressure, h, wetted_weight=None,
                    kernel: str = "gaussian_c1"):
    """Pressure (S,) in Pa at sensor points (S, 2), eq. (17), from all fluid particles
    (``wetted_weight``: :func:`jaxslosh.sph.boundaries.sensor_pressure`)."""
    if points.shape[0] == 0:
        return jnp.zeros((0,), position.dtype)
    force = body_force(motion, time, points)
    s = points.shape[0]
    n = position.shape[0]
    pos_j = jnp.broadcast_to(position[None], (s, n, 2))
    rho_j = jnp.broadcast_to(density[None], (s, n))
    p_j = jnp.broadcast_to(pressure[None], (s, n))
    mask = jnp.ones((s, n), bool)
    p, _ = sensor_pressure(points, force, pos_j, rho_j, p_j, mask, h, wetted_weight, kernel)
    return p
