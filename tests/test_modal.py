"""Linear modal theory (PHYSICS_NOTES s.2): diffrax against closed forms, pitch statics, the
rotation-centre term S_n, the Faltinsen record, and the automatic model choice."""

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxslosh
from helpers import make_scene
from jaxslosh.modal import (
    centre_of_mass,
    choose_model,
    closed_form_surge,
    modal_basis,
    probe_elevation,
    solve_modal,
)
from jaxslosh.motion import Motion, ramp_factor
from jaxslosh.output.records import compare, load_record, resolve_record
from jaxslosh.sph.potential import solve_wall_potential

CONFIGS = Path(__file__).parents[1] / "configs"


def test_coefficients_match_the_notes():
    b = modal_basis(1.73, 0.6, 9.81, 3)
    np.testing.assert_allclose(b.omega, [3.7674, 7.2999, 9.4376], atol=1e-4)
    np.testing.assert_allclose(b.P, [1.0144, -0.4232, 0.2546], atol=1e-4)
    assert b.S[0] == pytest.approx(0.5469, abs=1e-4)


@pytest.mark.parametrize("start", ["sine", "rest"])
def test_diffrax_equals_closed_forms(start):
    sigma = 0.83 * 3.7674
    scene = make_scene(tank={"length": 1.73, "height": 1.15}, fluid={"depth": 0.6},
                       surge={"amplitude": 0.02, "frequency": sigma, "start": start},
                       modal={"modes": 6}, run={"duration": 8.0}, numerics=None,
                       model="linear")
    t = np.linspace(0.0, 8.0, 401)
    sol = solve_modal(scene, t)
    exact = closed_form_surge(modal_basis(1.73, 0.6, 9.81, 6), 0.02, sigma, t, start)
    rel = np.abs(np.asarray(sol.zeta) - exact).max() / np.abs(exact).max()
    assert rel < 1e-6


def test_constant_tilt_gives_the_flat_inertial_surface():
    # Tilt ramped to theta0 and held, with critical damping: every mode settles to
    # -P_n g theta0 / omega_n^2, whose sum is -theta0 x' (the level inertial surface).
    theta0 = math.radians(2.0)
    scene = make_scene(tank={"length": 1.0, "height": 0.8}, fluid={"depth": 0.4},
                       pitch={"amplitude_deg": 2.0, "period": 1.0}, numerics=None,
                       modal={"modes": 60, "damping": 1.0}, run={"duration": 30.0},
                       model="linear")
    motion = Motion(surge=None, pitch=lambda t: theta0 * ramp_factor(t, 2.0),
                    center=scene.pitch_center, gravity=9.81)
    sol = solve_modal(scene, np.array([0.0, 30.0]), motion=motion)
    x = np.linspace(0.1, 0.9, 9)
    basis = modal_basis(1.0, 0.4, 9.81, 60)
    zeta = np.asarray(sol.zeta[-1]) @ np.sin(np.outer(basis.k, x - 0.5))
    # 60 odd modes: the sine series of x' is truncated at n = 119, error ~ l / (pi^2 n) ~ 1 mm
    # per rad; 2 % of the 17 mm tilt at the walls.
    np.testing.assert_allclose(zeta, -theta0 * (x - 0.5), atol=0.02 * theta0 * 0.5)


@pytest.mark.parametrize("center", ["bottom", "surface"])
def test_rotation_centre_term_matches_potential_flow(center):
    # Impulsive pitch rate: the modal theory says zeta'(0+) = -sum P_n (z_r + S_n) theta' sin.
    # An independent finite-volume Laplace solve of the rotation potential (dPsi/dn = rotation
    # velocity . n on the walls, Psi = 0 on the surface) gives the surface velocity directly.
    l, d, rate = 1.0, 0.4, 1.0
    nx, nz = 200, 80
    sx, sz = l / nx, d / nz
    ii, kk = np.meshgrid(np.arange(nx), np.arange(nz), indexing="ij")
    cells = np.stack([ii.ravel(), kk.ravel()], -1)
    cz = 0.0 if center == "bottom" else d
    _, grad = solve_wall_potential(cells, (sx, sz), nx,
                                   lambda x, z: (-rate * (z - cz), rate * (x - l / 2)))
    top = cells[:, 1] == nz - 1
    x = (cells[top, 0] + 0.5) * sx
    # Relative vertical velocity just under the surface: grad Psi minus the tank's own.
    w_rel = grad[top, 1] - rate * (x - l / 2)
    basis = modal_basis(l, d, 9.81, 200)
    z_r = cz - d
    w_modal = -(basis.P * (z_r + basis.S) * rate) @ np.sin(np.outer(basis.k, x - l / 2))
    inner = (x > 0.1) & (x < 0.9)
    scale = np.abs(w_modal[inner]).max()
    assert np.abs(w_rel[inner] - w_modal[inner]).max() < 0.02 * scale


def test_linear_model_against_the_faltinsen_record(tmp_path):
    scene = jaxslosh.load_scene(CONFIGS / "faltinsen_T1.3.toml", {"model": "linear"})
    res = jaxslosh.run(scene, out=tmp_path, progress=False, plot=False)
    assert res.attrs["model"] == "linear"
    t_r, e_r = load_record(resolve_record(scene.record.file, scene.source))
    m = compare(res.probe_time, res.elevation[:, 0], t_r, e_r, 0.0, 9.9)
    assert m["rms"] < 0.03                       # the notes: 0.024 m
    assert m["rms"] == pytest.approx(0.024, abs=0.0015)
    # Same layout as SPH. At t = 0 the tank already accelerates (x_s'' = -A omega^2 < 0): the
    # side-wall sensors at mid-depth sit antisymmetrically about hydrostatic, higher on the
    # right (the liquid is pushed towards +x).
    assert res.elevation.shape == (501, 1) and res.pressure.shape == (501, 2)
    assert res.pressure[0].mean() == pytest.approx(1000 * 9.81 * 0.3, rel=1e-9)
    assert res.pressure[0, 1] > res.pressure[0, 0]


def test_second_order_adds_crest_trough_asymmetry():
    scene = jaxslosh.load_scene(CONFIGS / "faltinsen_T1.3.toml", {"model": "second_order"})
    t = np.arange(501) * 0.02
    lin = np.asarray(probe_elevation(scene, solve_modal(scene, t)))[:, 0]
    sec = np.asarray(probe_elevation(scene, solve_modal(scene, t, second_order=True)))[:, 0]
    # Near the wall f_2 ~ +1: mode 2 raises crests and lifts troughs.
    assert sec.max() > lin.max() and sec.min() > lin.min()
    assert np.abs(sec - lin).max() < 0.5 * np.abs(lin).max()   # still a correction


def test_damping_is_differentiable():
    scene = jaxslosh.load_scene(CONFIGS / "faltinsen_T1.3.toml",
                                {"model": "linear", "modal.modes": 4, "run.duration": 4.0})
    t = np.arange(201) * 0.02

    def energy(xi):
        sol = solve_modal(scene, t, damping=xi * jnp.ones(4))
        return jnp.sum(probe_elevation(scene, sol) ** 2)

    g = jax.grad(energy)(0.01)
    fd = (energy(0.011) - energy(0.009)) / 0.002
    assert np.isfinite(float(g)) and float(g) < 0       # damping lowers the response
    assert float(g) == pytest.approx(float(fd), rel=1e-3)


def test_auto_picks_linear_when_small_and_sph_for_the_ceiling_case(tmp_path):
    small = jaxslosh.load_scene(CONFIGS / "small_amplitude.toml", {"model": "auto"})
    choice = choose_model(small)
    assert choice["model"] == "linear"
    res = jaxslosh.run(small, out=tmp_path, progress=False, plot=False)
    assert res.attrs["model"] == "linear" and "steepness" in res.attrs["model_reason"]
    ceiling = jaxslosh.load_scene(CONFIGS / "cuiliu_surge_0.9w1.toml", {"model": "auto"})
    choice = choose_model(ceiling)
    assert choice["model"] == "sph" and "reaches the ceiling" in choice["reason"]
    # In between, the Faltinsen scene (steepness 0.28) is a second-order case.
    falt = jaxslosh.load_scene(CONFIGS / "faltinsen_T1.3.toml", {"model": "auto"})
    assert choose_model(falt)["model"] == "second_order"


def test_centre_of_mass_of_the_modal_surface():
    # The closed form (mode sums) against the midpoint rule over 4000 cells of the same
    # surface, second-order model (mode 2 has no x moment but adds to z_c): equal to the
    # quadrature's error, ~1e-7 of the signal.
    scene = make_scene(model="second_order", surge={"amplitude": 0.01, "frequency_ratio": 0.9},
                       run={"duration": 2.0, "output_interval": 0.05})
    sol = solve_modal(scene, np.linspace(0.0, 2.0, 41), second_order=True)
    l, d = scene.tank.length, scene.fluid.depth
    x = (np.arange(4000) + 0.5) * l / 4000
    eta = np.asarray(probe_elevation(scene.replace(**{"probes.x": list(x)}), sol))
    com = np.asarray(centre_of_mass(scene, sol))
    x_c = l / 2 + (eta @ (x - l / 2)) / 4000 / d
    z_c = d / 2 + np.mean(eta**2, axis=1) / (2 * d)
    assert np.abs(com[:, 0] - l / 2).max() > 1e-4            # the tank did slosh
    np.testing.assert_allclose(com[:, 0] - l / 2, x_c - l / 2, atol=1e-7 * l)
    np.testing.assert_allclose(com[:, 1] - d / 2, z_c - d / 2, rtol=1e-5, atol=1e-12)


def test_sph_matches_linear_theory_at_small_amplitude(tmp_path):
    # A / l = 0.002 at 0.7 omega1: linear theory is the reference. dx = 0.03 (~1150 fluid
    # particles), the first 4 s (the largest crest comes at 3.4 s), the scene as it is
    # (settled 1 s, free-slip walls for eq. 9). Measured 2026-12-24: crest 3.9 % high (one
    # sample of a probe 0.05 m from the wall; 1.3 % from the lattice with the paper's walls).
    scene = jaxslosh.load_scene(CONFIGS / "small_amplitude.toml",
                                {"numerics.dx": 0.03, "run.duration": 4.0})
    l, d = scene.tank.length, scene.fluid.depth
    cells = (np.arange(16) + 0.5) * l / 16          # probes 1-16 at the cell centres
    scene = scene.replace(**{"probes.x": [*scene.probes.x, *cells]})
    sph = jaxslosh.run(scene, out=tmp_path / "sph", progress=False, plot=False)
    lin = jaxslosh.run(scene.replace(model="linear"), out=tmp_path / "lin", progress=False,
                       plot=False)
    crest_sph, crest_lin = sph.elevation[:, 0].max(), lin.elevation[:, 0].max()
    assert abs(crest_sph / crest_lin - 1.0) < 0.10
    # The liquid's centre of mass, which needs no probe: x_c - l/2 = int (x - l/2) eta dx
    # / (l d). SPH's particles against SPH's own surface (16 probes, midpoint rule: 0.2 % of
    # the signal for linear theory's surface), measured 0.9 % RMS; against linear theory's
    # closed form, 2.1 % RMS and 1.004 in amplitude (from the lattice with the paper's walls
    # 3.6 % and 0.996, mostly the start's lag; 5.8 % and 1.001 with the kernel of eq. (10)
    # as printed).
    rms = lambda a: float(np.sqrt(np.mean(a**2)))  # noqa: E731
    x_sph = sph.centre_of_mass[:, 0] - sph.centre_of_mass[0, 0]
    x_lin = lin.centre_of_mass[:, 0] - l / 2
    x_surface = sph.elevation[:, 1:] @ (cells - l / 2) / (16 * d)
    assert rms(x_sph - x_surface) < 0.04 * rms(x_lin)
    assert rms(x_sph - x_lin) < 0.05 * rms(x_lin)
    assert abs(np.dot(x_sph, x_lin) / np.dot(x_lin, x_lin) - 1.0) < 0.03
    # Wall pressure at mid-depth agrees too: sample by sample within the weakly-compressible
    # acoustic noise (~rho c0 dv, 1-2 % at Mach 0.1; measured 0.4 % at most), and on average
    # within 1 % (measured +0.28 %, the same small hydrostatic bias as in still water).
    np.testing.assert_allclose(sph.pressure[25:, 0], lin.pressure[25:, 0], rtol=0.02)
    assert abs(sph.pressure[25:, 0].mean() / lin.pressure[25:, 0].mean() - 1) < 0.01


@pytest.mark.parametrize("model", ["linear", "auto"])
def test_modal_models_from_the_command_line(tmp_path, model):
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "jaxslosh"]
    cfg = str(CONFIGS / "small_amplitude.toml")
    check = subprocess.run([*cmd, "check", cfg, "--set", f'model="{model}"'],
                           capture_output=True, text=True, timeout=300)
    assert check.returncode == 0, check.stderr
    assert ("linear" in check.stdout)
    run = subprocess.run([*cmd, "run", cfg, "--set", f'model="{model}"', "--out", str(tmp_path),
                          "--quiet"], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "linear modal theory" in run.stdout and (tmp_path / "probes.png").is_file()
    res = jaxslosh.load_results(tmp_path)
    assert res.attrs["model"] == "linear" and res.elevation.shape == (301, 1)
    if model == "auto":
        assert res.attrs["model_requested"] == "auto"
        assert "model = auto chose linear: steepness below" in run.stdout
