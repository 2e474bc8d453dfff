"""Heave and parametric sloshing: the body force of a heaving tank, Mathieu growth of mode 1
under heave at 2 omega1 in the modal tier and in SPH at the rate omega1 eps / 4, no growth
below the threshold eps = 4 xi with damping, and the energy budget with heave."""

import math

import numpy as np
import pytest
from scipy.signal import find_peaks

import jaxslosh
from jaxslosh.modal import output_times, solve_modal
from jaxslosh.motion import body_force, make_motion
from jaxslosh.scene import load_scene

CONFIG = "configs/heave_parametric.toml"


def growth_rate(t, eta, t0, t1):
    """Least-squares slope (1/s) of log |eta| at its peaks in [t0, t1]."""
    peaks, _ = find_peaks(np.abs(eta))
    tp, ap = t[peaks], np.abs(eta[peaks])
    keep = (tp >= t0) & (tp <= t1)
    return np.polyfit(tp[keep], np.log(ap[keep]), 1)[0]


def mathieu(scene):
    """(omega1, eps) of the scene's heave: eps = A (2 omega1)^2 / g."""
    w1 = scene.omega1
    return w1, scene.heave.amplitude * scene.motion_frequency(scene.heave) ** 2 / 9.81


def test_heave_is_a_time_varying_gravity():
    scene = load_scene(CONFIG)
    motion = make_motion(scene)
    import jax.numpy as jnp

    pos = jnp.asarray(np.random.default_rng(0).uniform(0, 1, (16, 2)))
    for t in (0.1, 0.37, 1.2):
        _, _, zdd = motion.heave_kinematics(jnp.asarray(t))
        f = body_force(motion, jnp.asarray(t), pos, None)
        assert np.allclose(f[:, 0], 0.0) and np.allclose(f[:, 1], -9.81 - float(zdd))
        omega = scene.motion_frequency(scene.heave)
        assert float(zdd) == pytest.approx(scene.heave.amplitude * omega**2
                                           * math.sin(omega * t), rel=1e-10)


def test_modal_growth_rate_is_omega1_eps_over_4():
    """The modal tier (mode 1 of 10, undamped) under heave at 2 omega1, eps = 0.3: the growth
    rate of |zeta_1| over 1-8 s is omega1 eps / 4 = 0.399 1/s within 2 % (the O(eps^2)
    correction of Mathieu's exponent at the tongue's centre is ~0.1 %; the rest is the peak
    sampling at 0.01 s)."""
    scene = load_scene(CONFIG, {"model": "linear"})
    w1, eps = mathieu(scene)
    t = output_times(scene)
    zeta = np.asarray(solve_modal(scene, t, rtol=1e-9, atol=1e-11).zeta[:, 0])
    assert growth_rate(t, zeta, 1.0, 8.0) == pytest.approx(w1 * eps / 4, rel=0.02)


@pytest.mark.parametrize("eps, growing", [(0.1, False), (0.4, True)])
def test_damped_threshold(eps, growing):
    """With damping ratio xi = 0.05 the threshold is eps = 4 xi = 0.2: at eps = 0.1 the
    mode-1 amplitude decays, at rate (eps / 4 - xi) omega1 within 5 %; at eps = 0.4 it grows at
    (eps / 4 - xi) omega1 within 5 %."""
    scene = load_scene(CONFIG, {"model": "linear", "modal.damping": 0.05,
                                "heave.amplitude": eps * 9.81 / (2 * load_scene(CONFIG).omega1)
                                ** 2})
    w1, eps_ = mathieu(scene)
    t = output_times(scene)
    zeta = np.asarray(solve_modal(scene, t, rtol=1e-9, atol=1e-11).zeta[:, 0])
    rate = growth_rate(t, zeta, 1.0, 8.0)
    assert (rate > 0) == growing
    assert rate == pytest.approx((eps_ / 4 - 0.05) * w1, rel=0.05)


def test_sph_growth_rate_is_omega1_eps_over_4(tmp_path):
    """SPH on the heave scene (dx = 0.025: 800 fluid particles, 12800 steps, artificial
    viscosity alpha = 0.01): the antisymmetric part of the two wall probes (mode 1) grows at
    omega1 eps / 4 within 10 % over 1-5 s (measured 0.944 of it; the deficit is the scheme's
    own damping of mode 1 and its frequency offset from linear theory), and the energy budget
    with heave closes within 1 % of the work done by the tank."""
    scene = load_scene(CONFIG, {"run.duration": 5.0})
    w1, eps = mathieu(scene)
    res = jaxslosh.run(scene, out=tmp_path / "heave", progress=False, plot=False)
    mode1 = 0.5 * (res.elevation[:, 0] - res.elevation[:, 1])
    rate = growth_rate(res.probe_time, mode1, 1.0, 5.0)
    assert rate == pytest.approx(w1 * eps / 4, rel=0.10)
    e = res.energy
    assert abs(e["residual"][-1]) < 0.01 * np.max(np.abs(e["tank_work"]))
