"""Kernel (eq. 10): normalisation in 2D and gradient consistency."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxslosh.sph.kernels import SUPPORT, kernel, kernel_dwdr, kernel_from_r2, kernel_gradient


def test_kernel_integrates_to_one():
    # Polar midpoint quadrature with 20000 radial cells: error O(1e-9), far below 1e-6.
    h = 0.013
    n = 20000
    r = (np.arange(n) + 0.5) * (SUPPORT * h / n)
    integral = np.sum(2 * np.pi * r * np.asarray(kernel(jnp.asarray(r), h))) * (SUPPORT * h / n)
    assert abs(integral - 1.0) < 1e-6


def test_kernel_vanishes_at_support_and_beyond():
    h = 0.02
    assert float(kernel(jnp.asarray(SUPPORT * h), h)) == 0.0
    assert float(kernel(jnp.asarray(1.01 * SUPPORT * h), h)) == 0.0
    # Continuous at the cut (the truncated Gaussian subtracts exp(-9)).
    assert abs(float(kernel(jnp.asarray(SUPPORT * h * (1 - 1e-9)), h))) < 1e-6 / h**2


def test_gradient_matches_finite_differences():
    # Central differences with step 1e-6 h in float64: truncation error ~1e-12 relative.
    h = 0.026
    rng = np.random.default_rng(0)
    pts = rng.uniform(-2.9 * h, 2.9 * h, size=(50, 2))
    eps = 1e-6 * h
    for p in pts:
        dr = jnp.asarray(p)
        g = np.asarray(kernel_gradient(dr, jnp.sum(dr * dr), h))
        for a in range(2):
            e = np.zeros(2)
            e[a] = eps
            fd = (float(kernel_from_r2(jnp.sum((dr + e) ** 2), h))
                  - float(kernel_from_r2(jnp.sum((dr - e) ** 2), h))) / (2 * eps)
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
