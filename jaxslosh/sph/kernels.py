"""Smoothing kernels in 2D, each written in r^2 (never r, see below).

``numerics.kernel = "gaussian_c1"`` (the default): the Gaussian of Colagrossi & Landrini,
paper eq. (10), truncated at 3h so that both W and its gradient vanish at the cut (C1):

    W(r, h) = (exp(-q^2) - e9 (10 - q^2)) / (pi h^2 (1 - 50.5 e9))    q = r / h < 3, else 0
    e9 = exp(-9)

The denominator is 2 pi int_0^{3h} r (exp(-q^2) - e9 (10 - q^2)) dr, so int W dA = 1 over the
disc of radius 3h. W has units 1/m^2, its gradient 1/m^3.

``numerics.kernel = "gaussian"`` is eq. (10) as PHYSICS_NOTES s.1 writes it, exp(-q^2) - e9,
normalised by pi h^2 (1 - 10 e9): the kernel of the releases before 2026-12-20, kept so that
their figures can be reproduced. Why it is not the default: that W is continuous at the
cut but its gradient jumps there by 6 e9 / (pi h^3) (0.09 % of its peak). Every pair force
m (p_i / rho_i^2 + p_j / rho_j^2) grad W then jumps as a particle crosses a neighbour's 3h
circle, and p is the hydrostatic pressure, up to rho g d, about 200 times the wave's
rho g eta at small amplitude: the jumps add up to forces that decide mode 1's response
to a surge by 2-7 % at every dx, with a sign and size set by h / dx (docs/models.md,
"The kernel's cut"). The C1 form removes them and changes W by at most 1.2e-3 of its peak
(e9 (10 - q^2) <= 10 e9) and grad W by e9 / exp(-q^2) relative (0.7 % at q = 2).

``numerics.kernel = "wendland_c2"``: the Wendland (1995) C2 kernel with support 2h
(Dehnen & Aly 2012, their table 1, in 2D; the kernel of DualSPHysics):

    W(r, h) = 7 / (4 pi h^2) (1 - q/2)^4 (2 q + 1)                    q = r / h < 2, else 0

int_0^2 2 pi q (1 - q/2)^4 (2q + 1) dq = 8 pi (4 B(3,5) + B(2,5)) = 8 pi (4/105 + 1/30)
= 4 pi / 7, so int W dA = 1. W, its gradient and its second derivative vanish at q = 2
(C2), and its Fourier transform is positive (no pairing instability at any neighbour
number, Dehnen & Aly 2012). Its support is 2h, not 3h: at h / dx = 1.5 a particle has
about 28 neighbours within 3 dx, where the Gaussian at h / dx = 1.3 has about 48 within
3.9 dx, so each step does about 0.6 of the pair work, and dt (proportional to h) is 15 %
longer. Its lattice sums are less exact at the same neighbour number (sum_j W_ij V_j on a
square lattice within 0.5 % of 1 at h / dx = 1.5, 1-3 % at 1.3; the Gaussian at 1.3 within
3e-5): what that costs in accuracy is measured in docs/models.md, "The Wendland kernel".

Everything is written in r^2, not r, where it can be: the Gaussian gradient
    grad_i W_ij = -2 r_ij (exp(-q^2) - e9) / (pi h^4 (1 - 50.5 e9))
has no 1/r, and the Wendland one,
    grad_i W_ij = -35 / (4 pi h^4) (1 - q/2)^3 r_ij,
none either; its q = sqrt(r^2) / h is taken through a guarded square root (value 0 and
derivative 0 at r = 0), so coincident particles, padded neighbour slots and reverse-mode
gradients never meet a sqrt(0) derivative or a 0/0.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

KERNELS = ("gaussian_c1", "gaussian", "wendland_c2")   # numerics.kernel
SUPPORTS = {"gaussian_c1": 3.0, "gaussian": 3.0, "wendland_c2": 2.0}   # support radius / h
SUPPORT = SUPPORTS["gaussian_c1"]  # the default kernel's support radius delta / h (paper: 3h)
_TAIL = math.exp(-SUPPORT**2)
# 2 pi int_0^3 q (exp(-q^2) - e9 (1 + S^2 - q^2)) dq = pi (1 - e9 (1 + (1 + S^2) S^2 - S^4 / 2))
# and, eq. (10) as printed, 2 pi int_0^3 q (exp(-q^2) - e9) dq = pi (1 - (1 + S^2) e9)
_NORM = {"gaussian_c1": 1.0 / (math.pi * (1.0 - _TAIL * (1.0 + (1.0 + SUPPORT**2) * SUPPORT**2
                                                         - 0.5 * SUPPORT**4))),
         "gaussian": 1.0 / (math.pi * (1.0 - (1.0 + SUPPORT**2) * _TAIL)),
         "wendland_c2": 7.0 / (4.0 * math.pi)}


def support(kind: str = "gaussian_c1") -> float:
    """The support radius of kernel ``kind`` in units of h (3 for the Gaussians, 2 for the
    Wendland C2); a pair interacts where r < support(kind) h."""
    try:
        return SUPPORTS[kind]
    except KeyError:
        raise ValueError(f"kernel {kind!r}: expected one of {', '.join(KERNELS)}") from None


def _half_q(q2):
    """q / 2 for q2 = q^2 >= 0 through a square root whose value and derivative are 0 at 0."""
    positive = q2 > 0.0
    return jnp.where(positive, 0.5 * jnp.sqrt(jnp.where(positive, q2, 1.0)), 0.0)


def kernel_from_r2(r2, h, kind: str = "gaussian_c1"):
    """W (1/m^2) as a function of the squared distance r2 (m^2) and smoothing length h (m);
    ``kind`` one of :data:`KERNELS` (static)."""
    q2 = r2 / (h * h)
    inside = q2 < support(kind) ** 2
    if kind == "wendland_c2":
        u = _half_q(q2)
        one_minus = 1.0 - u
        w = (one_minus * one_minus) ** 2 * (4.0 * u + 1.0) * (_NORM[kind] / (h * h))
        return jnp.where(inside, w, 0.0)
    tail = _TAIL * (1.0 + SUPPORT**2 - q2) if kind == "gaussian_c1" else _TAIL
    w = (jnp.exp(-q2) - tail) * (_NORM[kind] / (h * h))
    return jnp.where(inside, w, 0.0)


def kernel(r, h, kind: str = "gaussian_c1"):
    """W(|r|, h) (1/m^2) for a distance r (m)."""
    return kernel_from_r2(r * r, h, kind)


def kernel_gradient_factor(r2, h, kind: str = "gaussian_c1"):
    """F (1/m^4) with grad_i W_ij = F(r2) (r_i - r_j), for the squared distance r2 (m^2)."""
    q2 = r2 / (h * h)
    inside = q2 < support(kind) ** 2
    if kind == "wendland_c2":
        one_minus = 1.0 - _half_q(q2)
        # dW/dr / r = (7 / (4 pi h^2)) (-5 q / h) (1 - q/2)^3 / (q h)
        return jnp.where(inside, -5.0 * one_minus * one_minus * one_minus
                         * (_NORM[kind] / h**4), 0.0)
    tail = _TAIL if kind == "gaussian_c1" else 0.0
    return jnp.where(inside, -2.0 * (jnp.exp(-q2) - tail) * (_NORM[kind] / h**4), 0.0)


def kernel_gradient(dr, r2, h, kind: str = "gaussian_c1"):
    """grad_i W_ij (1/m^3) for dr = r_i - r_j (..., 2) with squared length r2 (...)."""
    return kernel_gradient_factor(r2, h, kind)[..., None] * dr


def kernel_dwdr(r, h, kind: str = "gaussian_c1"):
    """dW/dr (1/m^3) for a distance r (m) (used by tests against finite differences)."""
    return r * kernel_gradient_factor(r * r, h, kind)
