"""Kernel (eq. 10): normalisation in 2D, gradient consistency, and the cut at 3h."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxslosh.sph.kernels import (
    KERNELS,
    SUPPORT,
    kernel,
    kernel_dwdr,
    kernel_from_r2,
    kernel_gradient,
)


@pytest.mark.parametrize("kind", KERNELS)
def test_kernel_integrates_to_one(kind):
    # Polar midpoint quadrature with 20000 radial cells: error O(1e-9), far below 1e-6.
    h = 0.013
    n = 20000
    r = (np.arange(n) + 0.5) * (SUPPORT * h / n)
    w = np.asarray(kernel(jnp.asarray(r), h, kind))
    integral = np.sum(2 * np.pi * r * w) * (SUPPORT * h / n)
    assert abs(integral - 1.0) < 1e-6


def test_kernel_vanishes_at_support_and_beyond():
    h = 0.02
    assert float(kernel(jnp.asarray(SUPPORT * h), h)) == 0.0
    assert float(kernel(jnp.asarray(1.01 * SUPPORT * h), h)) == 0.0
    # Continuous at the cut, and so is its gradient (the C1 truncation, the default): just
    # inside, both are 1e-9 of their scale.
    inside = jnp.asarray(SUPPORT * h * (1 - 1e-9))
    assert abs(float(kernel(inside, h))) < 1e-6 / h**2
    assert abs(float(kernel_dwdr(inside, h))) < 1e-6 / h**3
    # Eq. (10) as printed ("gaussian") is continuous too, but its gradient jumps at the cut
    # by 6 exp(-9) / (pi h^3 (1 - 10 exp(-9))): 8.6e-4 of the gradient's peak at r = h / sqrt 2.
    assert abs(float(kernel(inside, h, "gaussian"))) < 1e-6 / h**2
    jump = abs(float(kernel_dwdr(inside, h, "gaussian")))
    peak = abs(float(kernel_dwdr(jnp.asarray(h / math.sqrt(2)), h, "gaussian")))
    assert jump / peak == pytest.approx(6 * math.exp(-9) / (math.sqrt(2) * math.exp(-0.5)),
                                        rel=1e-6)


@pytest.mark.parametrize("kind", KERNELS)
def test_gradient_matches_finite_differences(kind):
    # Central differences with step 1e-6 h in float64: truncation error ~1e-12 relative.
    h = 0.026
    rng = np.random.default_rng(0)
    pts = rng.uniform(-2.9 * h, 2.9 * h, size=(50, 2))
    eps = 1e-6 * h
    for p in pts:
        dr = jnp.asarray(p)
        g = np.asarray(kernel_gradient(dr, jnp.sum(dr * dr), h, kind))
        for a in range(2):
            e = np.zeros(2)
            e[a] = eps
            fd = (float(kernel_from_r2(jnp.sum((dr + e) ** 2), h, kind))
                  - float(kernel_from_r2(jnp.sum((dr - e) ** 2), h, kind))) / (2 * eps)
            assert abs(g[a] - fd) <= 1e-6 * (abs(fd) + 1.0 / h**3)


def test_dwdr_matches_autodiff_and_gradient_has_no_nan_at_zero():
    h = 0.02
    r = jnp.linspace(0.001, 2.9 * h, 40)
    auto = jax.vmap(jax.grad(lambda s: kernel(s, h)))(r)
    np.testing.assert_allclose(np.asarray(kernel_dwdr(r, h)), np.asarray(auto), rtol=1e-10)
    # Coincident particles: no sqrt(0) anywhere, so value and reverse-mode gradient are finite.
    f = lambda d: jnp.sum(kernel_gradient(d, jnp.sum(d * d), h))  # noqa: E731
    g = jax.grad(f)(jnp.zeros(2))
    assert np.all(np.isfinite(np.asarray(g)))
