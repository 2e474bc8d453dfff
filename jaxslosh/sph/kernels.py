"""Smoothing kernel: the Gaussian of Colagrossi & Landrini, paper eq. (10), truncated at 3h
so that both W and its gradient vanish at the cut (C1), in 2D.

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

Everything is written in r^2, never r: the gradient
    grad_i W_ij = -2 r_ij (exp(-q^2) - e9) / (pi h^4 (1 - 50.5 e9))
has no 1/r, so coincident particles, padded neighbour slots and reverse-mode gradients
never meet a sqrt(0) or a 0/0.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

SUPPORT = 3.0  # kernel support radius delta / h (paper: delta = 3h)
_TAIL = math.exp(-SUPPORT**2)
KERNELS = ("gaussian_c1", "gaussian")   # numerics.kernel: C1 cut (default), eq. (10) as printed
# 2 pi int_0^3 q (exp(-q^2) - e9 (1 + S^2 - q^2)) dq = pi (1 - e9 (1 + (1 + S^2) S^2 - S^4 / 2))
# and, eq. (10) as printed, 2 pi int_0^3 q (exp(-q^2) - e9) dq = pi (1 - (1 + S^2) e9)
_NORM = {"gaussian_c1": 1.0 / (math.pi * (1.0 - _TAIL * (1.0 + (1.0 + SUPPORT**2) * SUPPORT**2
                                                         - 0.5 * SUPPORT**4))),
         "gaussian": 1.0 / (math.pi * (1.0 - (1.0 + SUPPORT**2) * _TAIL))}


def kernel_from_r2(r2, h, kind: str = "gaussian_c1"):
    """W (1/m^2) as a function of the squared distance r2 (m^2) and smoothing length h (m);
    ``kind`` one of :data:`KERNELS` (static)."""
    q2 = r2 / (h * h)
    tail = _TAIL * (1.0 + SUPPORT**2 - q2) if kind == "gaussian_c1" else _TAIL
    w = (jnp.exp(-q2) - tail) * (_NORM[kind] / (h * h))
    return jnp.where(q2 < SUPPORT**2, w, 0.0)


def kernel(r, h, kind: str = "gaussian_c1"):
    """W(|r|, h) (1/m^2) for a distance r (m)."""
    return kernel_from_r2(r * r, h, kind)


def kernel_gradient_factor(r2, h, kind: str = "gaussian_c1"):
    """F (1/m^4) with grad_i W_ij = F(r2) (r_i - r_j), for the squared distance r2 (m^2)."""
    q2 = r2 / (h * h)
    tail = _TAIL if kind == "gaussian_c1" else 0.0
    return jnp.where(q2 < SUPPORT**2, -2.0 * (jnp.exp(-q2) - tail) * (_NORM[kind] / h**4), 0.0)


def kernel_gradient(dr, r2, h, kind: str = "gaussian_c1"):
    """grad_i W_ij (1/m^3) for dr = r_i - r_j (..., 2) with squared length r2 (...)."""
    return kernel_gradient_factor(r2, h, kind)[..., None] * dr


def kernel_dwdr(r, h, kind: str = "gaussian_c1"):
    """dW/dr (1/m^3) for a distance r (m) (used by tests against finite differences)."""
    return r * kernel_gradient_factor(r * r, h, kind)
