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
