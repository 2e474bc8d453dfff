"""Kernels (eq. 10 and the Wendland C2): normalisation in 2D, gradient consistency, and the
cut at the support (3h, 2h)."""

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
    support,
)


@pytest.mark.parametrize("kind", KERNELS)
def test_kernel_integrates_to_one(kind):
    # Polar midpoint quadrature with 20000 radial cells: error O(1e-9), far below 1e-6.
    h = 0.013
    n = 20000
    reach = support(kind) * h
    r = (np.arange(n) + 0.5) * (reach / n)
    w = np.asarray(kernel(jnp.asarray(r, jnp.float64), h, kind))
    integral = np.sum(2 * np.pi * r * w) * (reach / n)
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
    reach = 0.97 * support(kind) * h
    pts = rng.uniform(-reach, reach, size=(50, 2))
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


@pytest.mark.parametrize("kind", KERNELS)
def test_dwdr_matches_autodiff_and_gradient_has_no_nan_at_zero(kind):
    h = 0.02
    r = jnp.linspace(0.001, 0.97 * support(kind) * h, 40)
    auto = jax.vmap(jax.grad(lambda s: kernel(s, h, kind)))(r)
    np.testing.assert_allclose(np.asarray(kernel_dwdr(r, h, kind)), np.asarray(auto),
                               rtol=1e-10, atol=1e-12 / h**3)
    # Coincident particles: no sqrt(0) derivative anywhere, so value and reverse-mode
    # gradient are finite.
    f = lambda d: jnp.sum(kernel_gradient(d, jnp.sum(d * d), h, kind))  # noqa: E731
    g = jax.grad(f)(jnp.zeros(2))
    assert np.all(np.isfinite(np.asarray(g)))
    assert np.isfinite(float(jax.grad(lambda d: kernel_from_r2(jnp.sum(d * d), h, kind))(
        jnp.zeros(2))[0]))


def test_wendland_c2_closed_form_and_cut_at_2h():
    # W(0) = 7 / (4 pi h^2) (q = 0); W(h) = 7 / (4 pi h^2) (1/2)^4 3 = 21 / (64 pi h^2);
    # grad factor F(0) = -35 / (4 pi h^4); zero at and beyond 2h, and the gradient just
    # inside the cut is (1 - q/2)^3 ~ 1e-27 of its scale (C2: W, W' and W'' vanish there).
    h = 0.02
    assert float(kernel(jnp.asarray(0.0), h, "wendland_c2")) == pytest.approx(
        7 / (4 * math.pi * h**2), rel=1e-12)
    assert float(kernel(jnp.asarray(h), h, "wendland_c2")) == pytest.approx(
        21 / (64 * math.pi * h**2), rel=1e-12)
    assert float(kernel_gradient(jnp.zeros(2), jnp.asarray(0.0), h, "wendland_c2")[0]) == 0.0
    assert support("wendland_c2") == 2.0 and support("gaussian_c1") == SUPPORT == 3.0
    assert float(kernel(jnp.asarray(2 * h), h, "wendland_c2")) == 0.0
    inside = jnp.asarray(2 * h * (1 - 1e-9))
    assert abs(float(kernel_dwdr(inside, h, "wendland_c2"))) < 1e-12 / h**3
    with pytest.raises(ValueError, match="wendland_c2"):
        support("cubic")


def test_wendland_scene_has_its_support_in_the_walls_and_the_list():
    # The wall layers cover the support (ceil(2 x 1.5) = 3, the Gaussian's ceil(3 x 1.3) = 4)
    # and the neighbour list's interaction radius is 2h.
    from jaxslosh import load_scene
    from jaxslosh.sph.integrate import make_system

    overrides = {"numerics.dx": 0.04, "run.duration": 0.1}
    gauss = load_scene("configs/faltinsen_T1.3.toml", overrides)
    wend = load_scene("configs/faltinsen_T1.3.toml", {**overrides, "numerics.h_over_dx": 1.5,
                                                      "numerics.kernel": "wendland_c2"})
    assert (gauss.wall_layers, wend.wall_layers) == (4, 3)
    assert wend.kernel_support == pytest.approx(2 * 1.5 * 0.04)
    assert make_system(wend).neighbors.cutoff == pytest.approx(2 * 1.5 * 0.04)
