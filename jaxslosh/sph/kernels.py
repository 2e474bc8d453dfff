"""Smoothing kernel: the truncated Gaussian of Colagrossi & Landrini, paper eq. (10), in 2D.

    W(r, h) = (exp(-(r/h)^2) - exp(-9)) / (pi h^2 (1 - 10 exp(-9)))    for r < 3h, else 0

The denominator is 2 pi int_0^{3h} r (exp(-(r/h)^2) - exp(-9)) dr, so int W dA = 1 over the
disc of radius 3h (PHYSICS_NOTES s.1). W has units 1/m^2, its gradient 1/m^3.

Everything is written in r^2, never r: the gradient
    grad_i W_ij = -2 r_ij exp(-(r/h)^2) / (pi h^4 (1 - 10 exp(-9)))
has no 1/r, so coincident particles, padded neighbour slots and reverse-mode gradients
never meet a sqrt(0) or a 0/0.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

SUPPORT = 3.0  # kernel support radius delta / h (paper: delta = 3h)
_TAIL = math.exp(-SUPPORT**2)
_NORM = 1.0 / (math.pi * (1.0 - (1.0 + SUPPORT**2) * _TAIL))


def kernel_from_r2(r2, h):
    """W (1/m^2) as a function of the squared distance r2 (m^2) and smoothing length h (m)."""
    q2 = r2 / (h * h)
    w = (jnp.exp(-q2) - _TAIL) * (_NORM / (h * h))
    return jnp.where(q2 < SUPPORT**2, w, 0.0)


def kernel(r, h):
    """W(|r|, h) (1/m^2) for a distance r (m)."""
    return kernel_from_r2(r * r, h)


def kernel_gradient_factor(r2, h):
    """F (1/m^4) with grad_i W_ij = F(r2) (r_i - r_j), for the squared distance r2 (m^2)."""
    q2 = r2 / (h * h)
    return jnp.where(q2 < SUPPORT**2, -2.0 * jnp.exp(-q2) * (_NORM / h**4), 0.0)


def kernel_gradient(dr, r2, h):
    """grad_i W_ij (1/m^3) for dr = r_i - r_j (..., 2) with squared length r2 (...)."""
    return kernel_gradient_factor(r2, h)[..., None] * dr


def kernel_dwdr(r, h):
    """dW/dr (1/m^3) for a distance r (m) (used by tests against finite differences)."""
    q2 = (r / h) ** 2
    return jnp.where(q2 < SUPPORT**2, -2.0 * r * jnp.exp(-q2) * (_NORM / h**4), 0.0)
