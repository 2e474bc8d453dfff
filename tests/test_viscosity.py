"""Physical dissipation (jaxslosh.sph.viscosity): the laminar viscosity against an analytic
viscous decay, the boundary-layer damping against the formula it implements, the modal tier's
damping ratios from the same formula, and the energy budget with both terms on; the eddy
viscosity's strain rate on linear fields, its momentum and energy books, and its decay of a
vortex against the analytic field's dissipation."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import least_squares

import jaxslosh
from jaxslosh.modal.solve import damping_ratios
from jaxslosh.sph.integrate import make_system
from jaxslosh.sph.viscosity import (
    boundary_layer_damping_ratio,
    boundary_layer_geometry,
    strain_rate,
)

VORTEX_AMPLITUDE, VORTEX_SIZE = 0.05, 0.2   # m/s, m


def _vortex_decay_rate(nu: float, laminar: bool) -> tuple[float, float]:
    """(measured, analytic) decay rate (1/s) of the kinetic energy of a free-slip cell vortex.

    psi = (A L / pi) sin(pi x / L) sin(pi z / D) in an open tank L = D = 0.2 m: u = psi_z,
    w = -psi_x. It has no normal flow at the walls and the bottom, no shear stress there nor at
    the flat free surface (u_z = 0 at z = 0, D), and is an eigenmode of the Stokes operator:
    KE ~ exp(-2 nu k^2 t), k^2 = pi^2 (1/L^2 + 1/D^2). Its pressure rho A^2 / 4 ~ 0.03 Pa
    barely moves the surface. The laminar term leaves the walls free-slip, as this flow needs.
    dx = 0.01 (400 particles), 0.2 s, no artificial viscosity.
    """
    k = math.pi / VORTEX_SIZE
    return (_vortex_kinetic_decay(dict(viscosity=nu), dict(laminar_viscosity=laminar)),
            2 * nu * (2 * k * k))


def _vortex_kinetic_decay(fluid: dict, numerics: dict) -> float:
    """The decay rate (1/s) of the kinetic energy of :func:`_vortex_decay_rate`'s vortex,
    fitted after 0.05 s (the first acoustic adjustment), with these fluid and numerics keys
    (dx = 0.01 m and alpha = 0 unless given)."""
    length = depth = VORTEX_SIZE
    scene = jaxslosh.scene_from_dict(dict(
        name="vortex", model="sph", tank=dict(length=length, height=0.3),
        fluid=dict(depth=depth, **fluid), numerics=dict(dict(dx=0.01, alpha=0.0), **numerics),
        run=dict(duration=0.2, output_interval=0.01)))
    system = make_system(scene)
    x = np.asarray(system.initial_position)
    a, kx, kz = VORTEX_AMPLITUDE, math.pi / length, math.pi / depth
    u = a * (kz / kx) * np.sin(kx * x[:, 0]) * np.cos(kz * x[:, 1])      # psi = (a / kx) ...
    w = -a * np.cos(kx * x[:, 0]) * np.sin(kz * x[:, 1])
    state, nbrs = system.init(velocity=jnp.asarray(np.stack([u, w], -1), system.dtype))

    def body(carry, _):
        s, nb = carry
        s, nb, _ = system.step(s, nb)
        return (s, nb), 0.5 * jnp.sum(system.fluid_mass * jnp.sum(s.velocity**2, axis=-1))

    n = int(round(scene.run.duration / system.dt))
    _, kinetic = jax.jit(lambda s, nb: jax.lax.scan(body, (s, nb), None, length=n))(state, nbrs)
    t = (np.arange(n) + 1) * system.dt
    late = t > 0.05                    # after the first acoustic adjustment
    return float(-np.polyfit(t[late], np.log(np.asarray(kinetic)[late]), 1)[0])


def test_laminar_viscosity_decays_a_vortex_at_the_analytic_rate():
    # Measured 1.016 of 2 nu k^2 at nu = 2e-3 m^2/s (0.93 at nu = 5e-3, the same at dx =
    # 0.005: the free-slip walls are the kernel's truncation, first order in the wall layer).
    rate, theory = _vortex_decay_rate(2e-3, laminar=True)
    assert abs(rate / theory - 1) < 0.10
    # Without the term the scheme alone (alpha = 0) keeps the vortex: measured 3 % of the rate.
    inviscid, _ = _vortex_decay_rate(2e-3, laminar=False)
    assert inviscid < 0.1 * theory


def test_boundary_layer_damping_of_mode_1_matches_the_formula(tmp_path):
    """Free decay of mode 1 (l = 0.5 m, d = 0.25 m, a = 5 mm, dx = 0.0125) with [damping]
    breadth b = 0.05 m, nu = 1e-4 and nu = 0 as one two-case batch: the difference of the
    fitted amplitude decay rates is xi_1 omega_1 of PHYSICS_NOTES s.3 (0.427 1/s; measured
    1.005 of it over 3 s; 1.6 s here). The energy budget stays closed with the drag (its
    integration error is round-off against the dissipation)."""
    length, depth, breadth, nu = 0.5, 0.25, 0.05, 1e-4
    scene = jaxslosh.scene_from_dict(dict(
        name="bl", model="sph", tank=dict(length=length, height=0.5),
        fluid=dict(depth=depth, viscosity=nu), numerics=dict(dx=0.0125),
        initial=dict(surface_mode=1, surface_amplitude=0.005), damping=dict(breadth=breadth),
        probes=dict(x=[0.02]),
        run=dict(duration=1.6, output_interval=0.01, energy_budget=True),
        sweep={"fluid.viscosity": [0.0, nu]}))
    res = jaxslosh.sweep(scene, out=tmp_path, progress=False, plot=False)
    t = res.time

    def model(p):
        return p[0] * np.exp(-p[2] * t) * np.cos(p[1] * t + p[3]) + p[4]

    rates = [least_squares(lambda p, c=c: model(p) - res.elevation[c, :, 0],
                           [0.005, 7.5, 0.0, 0.0, 0.0]).x[2] for c in range(2)]
    omega, geometry = boundary_layer_geometry(1, length, depth, 9.81)
    expected = boundary_layer_damping_ratio(nu, omega, geometry, breadth) * omega
    assert abs((rates[1] - rates[0]) / expected - 1) < 0.10
    energy = res.energy
    assert energy["dissipation"][1, -1] > 1.5 * energy["dissipation"][0, -1]
    assert abs(energy["integration_error"][1, -1]) < 0.01 * energy["dissipation"][1, -1]


def test_modal_damping_ratios_from_the_boundary_layers():
    # PHYSICS_NOTES s.3: water in the paper's tank (l = 1.73, d = 0.6) in 2D, xi_1 ~ 2.6e-4.
    base = jaxslosh.load_scene("configs/small_amplitude.toml", {"model": "linear"})
    plain = damping_ratios(base)
    scene = base.replace(**{"damping.mode": 1})
    xi = damping_ratios(scene) - plain
    assert xi[0] == pytest.approx(2.57e-4, rel=0.01)
    # mode n: sqrt(nu / (2 omega_n)) (G_n + 1/b), computed independently here
    for i, n in enumerate((1, 3, 5)):
        k = n * math.pi / 1.73
        omega = math.sqrt(9.81 * k * math.tanh(k * 0.6))
        s = math.sinh(2 * k * 0.6)
        g = k / s + (1 - 2 * k * 0.6 / s) / 1.73
        assert xi[i] == pytest.approx(math.sqrt(1e-6 / (2 * omega)) * g, rel=1e-9)
    side = damping_ratios(base.replace(**{"damping.breadth": 0.5})) - plain
    assert side[0] == pytest.approx(xi[0] + math.sqrt(1e-6 / (2 * 3.7674)) / 0.5, rel=1e-3)


def test_wall_viscosity_scales_only_the_wall_pairs_of_the_artificial_viscosity():
    # Liquid sliding as a rigid body along the bottom (v = 0.2 m/s in x, tank at rest): every
    # fluid pair has v_ij = 0, so eq. (9) acts only between fluid and wall particles. With
    # numerics.wall_viscosity = 0 the acceleration is then that of alpha = 0 to round-off; the
    # wall part is linear in the factor, and it opposes the sliding (a drag from the walls).
    scene = jaxslosh.scene_from_dict(dict(
        name="slide", model="sph", tank=dict(length=0.4, height=0.3), fluid=dict(depth=0.1),
        numerics=dict(dx=0.02, alpha=0.05, dtype="float64"),
        run=dict(duration=0.01, output_interval=0.01)))
    system = make_system(scene)
    state, nbrs = system.init()
    v = jnp.zeros_like(state.velocity).at[:, 0].set(0.2)

    def acc(**change):
        params = dataclasses.replace(system.params, **{k: jnp.asarray(x, system.dtype)
                                                       for k, x in change.items()})
        return np.asarray(system.acceleration(params, state.position, v, state.density,
                                              state.step, nbrs.idx))

    free, no_av = acc(wall_viscosity=0.0), acc(alpha=0.0)
    scale = np.max(np.abs(acc() - no_av))
    assert scale > 1e-3                      # the wall pairs' part is there at factor 1 ...
    np.testing.assert_allclose(free, no_av, rtol=0, atol=1e-12 * scale)   # ... and gone at 0
    np.testing.assert_allclose(acc(wall_viscosity=2.0) - free, 2 * (acc() - free), rtol=1e-10,
                               atol=1e-12 * scale)
    near_bottom = np.asarray(state.position)[:, 1] < 3 * system.params.h
    assert np.mean((acc() - free)[near_bottom, 0]) < 0


def _lattice_pairs(velocity_of):
    """(system, state, pairs, volume_j, fluid_j) of a still 0.3 x 0.3 m block at dx = 0.01 with
    the velocity field ``velocity_of(x) -> (N, 2)`` (m/s)."""
    scene = jaxslosh.scene_from_dict(dict(
        name="lattice", model="sph", tank=dict(length=0.3, height=0.4), fluid=dict(depth=0.3),
        numerics=dict(dx=0.01), run=dict(duration=0.01, output_interval=0.01)))
    system = make_system(scene)
    state, nbrs = system.init()
    velocity = jnp.asarray(velocity_of(np.asarray(state.position)), system.dtype)
    j, mask, pairs, thermo = system.fluid_pairs(system.params, state.position, velocity,
                                                nbrs.idx, state.density)
    return system, state, pairs, thermo[..., 2], mask & (j < system.n_fluid)


@pytest.mark.parametrize("field, expected", [
    ("shear", 2.0),        # v = (2 z, 0): S_xz = 1, |S| = sqrt(2 * 2 * 1) = 2 1/s
    ("strain", 3.0),       # v = (1.5 x, -1.5 z): |S| = sqrt(2 (1.5^2 + 1.5^2)) = 3 1/s
    ("rotation", 0.0),     # v = 3 (-z, x): rigid rotation, S = 0
])
def test_strain_rate_of_linear_fields_is_exact_at_every_particle(field, expected):
    # The renormalised gradient (E2) is exact for a linear field, also where the support is
    # truncated (free surface, walls): measured within 1e-6 1/s everywhere in float32, where
    # a plain kernel sum reads 0.76 1/s of a 3 rad/s rotation at the surface.
    def velocity(x):
        if field == "shear":
            return np.stack([2.0 * x[:, 1], 0.0 * x[:, 0]], -1)
        if field == "strain":
            return np.stack([1.5 * x[:, 0], -1.5 * x[:, 1]], -1)
        return np.stack([-3.0 * x[:, 1], 3.0 * x[:, 0]], -1)

    _, _, pairs, volume_j, fluid_j = _lattice_pairs(velocity)
    s = np.asarray(strain_rate(pairs, volume_j, fluid_j))
    np.testing.assert_allclose(s, expected, rtol=0, atol=1e-4)


def test_eddy_viscosity_conserves_momentum_and_books_its_dissipation():
    # The pair term (E3) with nu_t of a random flow: zero net force (m_i C_ij symmetric), a
    # negative power, and the energy budget's laminar dissipation equal to that power.
    rng = np.random.default_rng(3)
    system, state, *_ = _lattice_pairs(lambda x: np.zeros_like(x))
    velocity = jnp.asarray(0.3 * rng.standard_normal(state.velocity.shape), system.dtype)
    nbrs = system.neighbors.allocate(system.all_positions(state.position))

    def accelerations(eddy):
        params = dataclasses.replace(system.params, eddy_viscosity=eddy,
                                     smagorinsky=jnp.asarray(0.5, system.dtype))
        return system.acceleration(params, state.position, velocity, state.density,
                                   state.step, nbrs.idx, parts=True)

    (with_eddy, (_, _, booked)), (without, _) = accelerations(True), accelerations(False)
    m = np.asarray(system.fluid_mass)[:, None]
    eddy_acc = np.asarray(with_eddy - without, np.float64)
    power = float(np.sum(m * np.asarray(velocity) * eddy_acc))
    assert power < 0
    np.testing.assert_allclose(np.sum(m * eddy_acc, axis=0), 0.0,
                               atol=1e-5 * np.sum(m * np.abs(eddy_acc)))
    np.testing.assert_allclose(float(booked), -power, rtol=1e-4)


def test_smagorinsky_viscosity_decays_a_vortex_at_the_predicted_rate():
    # The free-slip cell vortex of _vortex_decay_rate with only the eddy viscosity on (C_s = 1,
    # Delta = dx = 0.01 m): its kinetic energy decays at P / KE with P = int (C_s Delta)^2 |S|
    # |grad v|^2 dA, the Morris form's dissipation of the analytic field. Measured 0.99 of it
    # (the scheme's own decay, -0.009 1/s, taken off; 0.88 at C_s = 2, where the amplitude and
    # with it nu_t fall by 3 % over the fit).
    length = VORTEX_SIZE
    a, kx, kz, cs, dx = VORTEX_AMPLITUDE, math.pi / length, math.pi / length, 1.0, 0.01

    def rate(eddy):
        return _vortex_kinetic_decay({}, dict(dx=dx, smagorinsky=cs, eddy_viscosity=(
            "smagorinsky" if eddy else "none")))

    g = np.linspace(0.0, length, 401)
    x, z = np.meshgrid(g, g, indexing="ij")
    ux, wz = a * kz * np.cos(kx * x) * np.cos(kz * z), -a * kz * np.cos(kx * x) * np.cos(kz * z)
    uz = -a * kz**2 / kx * np.sin(kx * x) * np.sin(kz * z)
    wx = a * kx * np.sin(kx * x) * np.sin(kz * z)
    strain = np.sqrt(2 * (ux**2 + wz**2 + 2 * (0.5 * (uz + wx)) ** 2))
    power = (cs * dx) ** 2 * strain * (ux**2 + uz**2 + wx**2 + wz**2)
    kinetic = 0.5 * ((a * kz / kx * np.sin(kx * x) * np.cos(kz * z)) ** 2
                     + (a * np.cos(kx * x) * np.sin(kz * z)) ** 2)
    predicted = (np.trapezoid(np.trapezoid(power, g), g)
                 / np.trapezoid(np.trapezoid(kinetic, g), g))
    assert abs((rate(True) - rate(False)) / predicted - 1) < 0.08

