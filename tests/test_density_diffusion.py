"""delta-SPH density diffusion (jaxslosh.sph.forces.density_diffusion_rate): zero for a uniform
field, conservative (sum_i V_i D_i = 0), and the hydrostatically consistent form (Fourtakas et
al. 2019) leaves a hydrostatic column as it is where Molteni & Colagrossi's form does not."""

import jax.numpy as jnp
import numpy as np
import pytest

from helpers import make_scene
from jaxslosh.sph.integrate import make_system


def _diffusion(form, density=None, velocity=None):
    """(system, D (Nf,)) of the small test tank at rest: with zero velocity eq. (7) vanishes
    and the density rate is the diffusion term alone."""
    system = make_system(make_scene(numerics={"density_diffusion": form, "delta": 0.1}))
    nbrs = system.neighbors.allocate(system.all_positions(system.initial_position))
    rho = system.initial_density if density is None else density
    v = jnp.zeros_like(system.initial_position) if velocity is None else velocity
    rate = system.density_rate(system.params, system.initial_position, v, rho, nbrs.idx)
    return system, np.asarray(rate)


def test_uniform_field_diffuses_nothing():
    system, rate = _diffusion("molteni", density=jnp.full((384,), 1000.0))
    assert np.max(np.abs(rate)) < 1e-9


@pytest.mark.parametrize("form", ["molteni", "fourtakas"])
def test_diffusion_is_conservative(form):
    """Random densities (+-1 %): sum_i V_i D_i = 0 to round-off (antisymmetric pairs), while
    the individual rates are of order delta h c0 |grad^2 rho| h^2 / h^2."""
    rng = np.random.default_rng(0)
    system, _ = _diffusion(form)
    rho = system.initial_density * (1 + 0.01 * jnp.asarray(rng.uniform(-1, 1, 384)))
    _, rate = _diffusion(form, density=rho)
    volume = np.asarray(system.fluid_mass / rho)
    total = float(np.sum(volume * rate))
    assert abs(total) < 1e-9 * float(np.sum(volume * np.abs(rate)))
    assert np.max(np.abs(rate)) > 1.0


def test_hydrostatic_column_stays_hydrostatic():
    """The initial hydrostatic column (density growing with depth, eq. 16): the
    hydrostatically consistent form diffuses at most 1e-4 of what Molteni's does (measured
    1.6e-6); Molteni's pulls the truncated-support rows near the surface and the walls
    towards uniform density."""
    _, molteni = _diffusion("molteni")
    _, fourtakas = _diffusion("fourtakas")
    assert np.max(np.abs(molteni)) > 0.1           # kg/m^3/s: a real drift of the column
    assert np.max(np.abs(fourtakas)) < 1e-4 * np.max(np.abs(molteni))
