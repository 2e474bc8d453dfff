"""Convergence in the time step (issue 16): the kick-drift-kick step of
jaxslosh.sph.integrate is second order in the velocities and first order in the positions
(the continuity rate is taken at the end-of-step positions, eq. 7 at r^{n+1}: a first-order
density drift), and the run converges as dt is refined below the stability limit.

Scene: the small test tank (384 fluid particles, float64) surged at omega1 for 0.2 s, with
fixed numerics.dt = limit, limit / 2, limit / 4 against limit / 16 as the reference (about
0.3 s of CPU per 100 steps). Measured (2026-12-16): position errors 8.4, 4.1, 1.8 um (order
1.0-1.2), velocity errors 0.77, 0.19, 0.051 mm/s (order 1.9-2.0)."""

import math

import numpy as np
import pytest

import jaxslosh
from helpers import make_scene
from jaxslosh.sph.timestep import STABLE_CFL, default_time_step, time_step_limit

OUT = 0.02   # s, output interval


def _final(scene, dt, tmp_path):
    res = jaxslosh.run(scene.replace(**{"numerics.dt": dt}), out=tmp_path / f"{dt:.3e}",
                       progress=False, plot=False)
    last = res.snapshot(-1)
    return last["position"], last["velocity"]


@pytest.fixture(scope="module", params=["none", "antuono"])
def refinement(request, tmp_path_factory):
    scene = make_scene(surge={"amplitude": 0.01, "frequency_ratio": 1.0},
                       numerics={"density_diffusion": request.param},
                       run={"duration": 0.2, "output_interval": OUT, "snapshot_interval": 0.2,
                            "checkpoint_interval": 0.0})
    steps = math.ceil(OUT / time_step_limit(scene))      # steps per output at the limit
    tmp = tmp_path_factory.mktemp("dt")
    dts = [OUT / (steps * k) for k in (1, 2, 4, 16)]
    return request.param, [_final(scene, dt, tmp) for dt in dts]


def _orders(errors):
    return [math.log2(a / b) for a, b in zip(errors, errors[1:], strict=False)]


def test_velocities_converge_at_second_order(refinement):
    """Second order without density diffusion. With it, the diffusion D(rho^n) enters the
    first-order density drift and relaxes the density at a rate ~ delta c0 / h, which carries
    that first-order error into the velocities: measured errors 0.091, 0.040, 0.017 mm/s
    (order 1.2-1.3), 3-8x below the undiffused step's (0.77, 0.19, 0.051 mm/s), whose density
    noise it smooths."""
    diffusion, (*runs, (_, v_ref)) = refinement
    errors = [float(np.max(np.abs(v - v_ref))) for _, v in runs]
    assert errors[0] < 2e-3                        # m/s: already small at the limit
    assert min(_orders(errors)) > (1.6 if diffusion == "none" else 1.0), errors


def test_positions_converge_at_first_order(refinement):
    _, (*runs, (p_ref, _)) = refinement
    errors = [float(np.max(np.abs(p - p_ref))) for p, _ in runs]
    assert errors[0] < 2e-5                        # m: a thousandth of a particle spacing
    assert min(_orders(errors)) > 0.8, errors


def test_default_step_sits_below_the_stability_edge():
    scene = make_scene(surge={"amplitude": 0.01, "frequency_ratio": 1.0})
    h, c0 = scene.smoothing_length, scene.sound_speed
    dt = default_time_step(scene)
    assert dt <= time_step_limit(scene)
    assert dt * (c0 + math.sqrt(scene.fluid.gravity * scene.fluid.depth)) / h <= \
        scene.numerics.cfl + 1e-12 < STABLE_CFL


def test_sound_speed_follows_the_speed_the_walls_can_give_the_liquid():
    # U = max(sqrt(g d), sqrt(2 g s)), s the end walls' stroke (Scene.speed_scale); c0 = U /
    # mach and dt = cfl h / (c0 + U). A deep tank keeps c0 = 10 sqrt(g d).
    g = 9.81
    deep = jaxslosh.load_scene("configs/faltinsen_T1.3.toml")
    assert deep.speed_scale == pytest.approx(math.sqrt(g * 0.6), rel=1e-12)
    assert deep.sound_speed == pytest.approx(10 * math.sqrt(g * 0.6), rel=1e-12)
    # Shallow water swayed from rest by A = 0.06 m: x_s = A (cos wt - 1) sweeps s = 2 A.
    shallow = jaxslosh.load_scene("configs/stress/shallow_bore.toml")
    assert shallow.speed_scale == pytest.approx(math.sqrt(2 * g * 0.12), rel=1e-6)
    assert shallow.sound_speed == pytest.approx(shallow.speed_scale / 0.1, rel=1e-12)
    assert shallow.replace(**{"numerics.mach": 0.05}).sound_speed == \
        pytest.approx(shallow.speed_scale / 0.05, rel=1e-12)
    dt = default_time_step(shallow)
    h = shallow.smoothing_length
    assert dt * (shallow.sound_speed + shallow.speed_scale) / h <= shallow.numerics.cfl + 1e-12
    # Pitch +-theta_a raises each end wall by (l / 2) sin theta_a: s = l sin theta_a.
    shallow_tank = dict(fluid={"depth": 0.02}, numerics={"dx": 0.005}, run={"duration": 20.0})
    pitched = make_scene(surge=None, pitch={"amplitude_deg": 10.0, "frequency_ratio": 1.0},
                         **shallow_tank)
    s = pitched.tank.length * math.sin(math.radians(10.0))
    assert pitched.speed_scale == pytest.approx(math.sqrt(2 * g * s), rel=1e-4)
    # An irregular sea gets the same c0 whatever its seed: s = 6 sqrt(m0).
    sea = {"significant_amplitude": 0.05, "peak_frequency_ratio": 1.0}
    seeds = [make_scene(surge=None, irregular_surge={**sea, "seed": k}, **shallow_tank)
             for k in (0, 1)]
    assert seeds[0].sound_speed == seeds[1].sound_speed
    assert seeds[0].speed_scale == pytest.approx(math.sqrt(2 * g * 3 * 0.05), rel=0.05)
