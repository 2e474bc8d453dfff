"""delta-SPH density diffusion (jaxslosh.sph.forces.density_diffusion_rate): zero for a uniform
field, conservative (sum_i V_i D_i = 0), the hydrostatically consistent forms (Fourtakas et
al. 2019, and Antuono et al. 2010 on the same difference) leave a hydrostatic column as it is
where Molteni & Colagrossi's form does not, and Antuono's renormalised form also leaves a
linear (non-hydrostatic) density field as it is where the support is truncated."""

import jax.numpy as jnp
import numpy as np
import pytest

from helpers import make_scene
from jaxslosh.runtime import float64
from jaxslosh.sph.integrate import make_system


def _diffusion(form, density=None, velocity=None, dtype="float32"):
    """(system, D (Nf,)) of the small test tank at rest: with zero velocity eq. (7) vanishes
    and the density rate is the diffusion term alone."""
    system = make_system(make_scene(numerics={"density_diffusion": form, "delta": 0.1,
                                              "dtype": dtype}))
    nbrs = system.neighbors.allocate(system.all_positions(system.initial_position))
    rho = system.initial_density if density is None else density
    v = jnp.zeros_like(system.initial_position) if velocity is None else velocity
    rate = system.density_rate(system.params, system.initial_position, v, rho, nbrs.idx)
    return system, np.asarray(rate)


def test_uniform_field_diffuses_nothing():
    system, rate = _diffusion("molteni", density=jnp.full((384,), 1000.0))
    assert np.max(np.abs(rate)) < 1e-9


@pytest.mark.parametrize("form", ["molteni", "fourtakas", "antuono"])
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


@pytest.mark.parametrize("form", ["fourtakas", "antuono"])
def test_hydrostatic_column_stays_hydrostatic(form):
    """The initial hydrostatic column (density growing with depth, eq. 16): the
    hydrostatically consistent forms diffuse at most 1e-4 of what Molteni's does (measured
    5e-5 and 4e-5 in float32, float32 round-off of rho ~ 1000); Molteni's pulls the
    truncated-support rows near the surface and the walls towards uniform density."""
    _, molteni = _diffusion("molteni")
    _, consistent = _diffusion(form)
    assert np.max(np.abs(molteni)) > 0.1           # kg/m^3/s: a real drift of the column
    assert np.max(np.abs(consistent)) < 1e-4 * np.max(np.abs(molteni))


def test_renormalized_form_leaves_a_linear_field():
    """Hydrostatic column plus a linear density field rho' = (1e-2 x + 2e-2 z) kg/m^3 (a
    wave's dynamic pressure, locally), in float64: Fourtakas' form diffuses it at the free
    surface and the walls, where sum_j r_ji F_ij V_j does not vanish (an O(delta c0
    |grad rho'|) rate that does not fall with h; measured 0.037 kg/m^3/s); Antuono's
    renormalised form leaves it (psi is zero for a linear field; measured 1.1e-4 kg/m^3/s,
    the Tait curvature of the column at second order)."""
    with float64():
        system, _ = _diffusion("molteni", dtype="float64")
        x, z = system.initial_position[:, 0], system.initial_position[:, 1]
        rho = system.initial_density + 1e-2 * x + 2e-2 * z
        _, fourtakas = _diffusion("fourtakas", density=rho, dtype="float64")
        _, antuono = _diffusion("antuono", density=rho, dtype="float64")
    assert np.max(np.abs(fourtakas)) > 0.02
    assert np.max(np.abs(antuono)) < 0.01 * np.max(np.abs(fourtakas))


def test_molteni_diffusion_takes_compression_energy_out():
    """The compression energy EC = sum_i m_i e(rho_i) (jaxslosh.sph.energy) changes under the
    diffusion alone at the rate sum_i m_i (p_i / rho_i^2) D_i. For Molteni's form it is
    -delta h c0 sum_ij V_i V_j |F_ij| (rho_j - rho_i)(p_j / rho_j - p_i / rho_i) <= 0 (p / rho
    grows with rho): smoothing a density noise of +-1 % dissipates its acoustic energy, and
    the energy budget books it as energy/diffusion_work < 0."""
    from jaxslosh.sph.energy import density_correction_work

    rng = np.random.default_rng(1)
    system, _ = _diffusion("molteni", dtype="float64")
    with float64():
        rho = system.initial_density * (1 + 0.01 * jnp.asarray(rng.uniform(-1, 1, 384)))
        _, rate = _diffusion("molteni", density=rho, dtype="float64")
        dt = 1e-4
        work, spray = density_correction_work(system.fluid_mass, rho, rho + dt * rate, None,
                                              jnp.asarray(rate), dt, system.params)
    assert float(work) < 0.0
    assert spray == 0.0


def test_the_booked_density_work_is_the_compression_energy_change():
    """One density drift rho^{n+1} = rho^n + dt (C + D) (continuity C, diffusion D, a noisy
    field moving at 0.1 m/s): the trapezoidal booking of jaxslosh.sph.energy,
    W(C) + W(D) = dt sum_i m_i [(p/rho^2)(rho^n) + (p/rho^2)(rho^{n+1})] / 2 (C_i + D_i),
    equals the exact change of EC up to the rule's error, O((drho / rho)^2) relative (float64:
    1.9e-6 of the change at dt = 1e-4 s, where this field's density moves by ~0.1 % in a
    step, and 100 times less at dt = 1e-5 s, which the test takes), so the budget books the
    diffusion's share of EC exactly in the limit; and the spray rule's share is
    e(after) - e(before) particle by particle, < 0 (e has its minimum 0 at rho0: lifting a
    particle under tension to rho0 frees the energy the tension stored)."""
    from jaxslosh.sph.energy import compression_energy, density_correction_work

    rng = np.random.default_rng(2)
    system = make_system(make_scene(numerics={"density_diffusion": "antuono", "delta": 0.1,
                                              "dtype": "float64", "spray_ambient": True}))
    with float64():
        nbrs = system.neighbors.allocate(system.all_positions(system.initial_position))
        rho = system.initial_density * (1 + 0.005 * jnp.asarray(rng.uniform(-1, 1, 384)))
        v = jnp.asarray(rng.normal(0.0, 0.1, (384, 2)))
        c, d, *_ = system.density_rates(system.params, system.initial_position, v, rho,
                                       nbrs.idx)
        dt = 1e-5
        after = rho + dt * (c + d)
        w_c, _ = density_correction_work(system.fluid_mass, rho, after, None, c, dt,
                                         system.params)
        w_d, _ = density_correction_work(system.fluid_mass, rho, after, None, d, dt,
                                         system.params)
        m = system.fluid_mass
        change = compression_energy(after, m, system.params) - compression_energy(rho, m,
                                                                                  system.params)
        lifted = jnp.maximum(after, system.params.rho0)
        _, spray = density_correction_work(m, rho, after, lifted, None, dt, system.params)
        spray_change = (compression_energy(lifted, m, system.params)
                        - compression_energy(after, m, system.params))
    assert abs(float(w_d)) > 1e-3 * abs(float(change))        # the diffusion's share counts
    assert float(w_c + w_d) == pytest.approx(float(change), rel=1e-7)
    assert float(spray) == pytest.approx(float(spray_change), rel=1e-9)
    assert float(spray) < 0.0       # lifted to rho0 from a tension: its stored energy freed
