"""Tank-frame body force (eqs. 14-15): Coriolis does no work, small-angle limit, autodiff."""

import math

import jax
import jax.numpy as jnp
import numpy as np

from helpers import make_scene
from jaxslosh.motion import body_force, make_motion


def _pitch_scene(center=(0.0, 0.0), amp_deg=10.0, surge_amp=0.05):
    return make_scene(surge={"amplitude": surge_amp, "frequency": 3.0, "phase_deg": 20.0},
                      pitch={"amplitude_deg": amp_deg, "frequency": 2.5, "phase_deg": 40.0,
                             "center": list(center)})


def test_coriolis_does_no_work():
    motion = make_motion(_pitch_scene())
    rng = np.random.default_rng(0)
    pos = jnp.asarray(rng.uniform(0, 0.8, (64, 2)))
    vel = jnp.asarray(rng.normal(0, 1, (64, 2)))
    for t in (0.1, 0.7, 1.3):
        t = jnp.asarray(t)
        coriolis = body_force(motion, t, pos, vel) - body_force(motion, t, pos, None)
        power = jnp.sum(coriolis * vel, axis=-1)
        assert float(jnp.max(jnp.abs(power))) < 1e-12
        assert float(jnp.max(jnp.abs(coriolis))) > 1e-3  # the term is really there


def test_small_angle_limit_is_eqs_14_15_with_corrected_sign():
    # Rotation about the frame origin, as eqs. (14)-(15) assume. The exact force differs from
    # the printed small-angle form only through the rotated surge term, (-xdd cos, +xdd sin):
    # the difference is xdd (1 - cos th, sin th) = O(xdd theta).
    amp = 1e-4  # degrees
    scene = _pitch_scene(center=(0.0, 0.0), amp_deg=amp)
    motion = make_motion(scene)
    g = scene.fluid.gravity
    rng = np.random.default_rng(1)
    pos = jnp.asarray(rng.uniform(0, 0.8, (32, 2)))
    vel = jnp.asarray(rng.normal(0, 1, (32, 2)))
    for t in (0.05, 0.5, 1.1):
        t = jnp.asarray(t)
        th, thd, thdd = motion.pitch_kinematics(t)
        _, _, xdd = motion.surge_kinematics(t)
        x, z, u, w = pos[:, 0], pos[:, 1], vel[:, 0], vel[:, 1]
        f1 = -g * jnp.sin(th) + z * thdd + x * thd**2 + 2 * thd * w - xdd        # eq. (14)
        f2 = -g * jnp.cos(th) - x * thdd + z * thd**2 - 2 * thd * u              # eq. (15)
        f = body_force(motion, t, pos, vel)
        bound = abs(float(xdd)) * abs(float(th)) * 1.01 + 1e-13
        assert float(jnp.max(jnp.abs(f[:, 0] - f1))) <= bound
        assert float(jnp.max(jnp.abs(f[:, 1] - f2))) <= bound


def test_autodiff_kinematics_match_closed_forms():
    scene = _pitch_scene(center=(0.4, 0.0))
    motion = make_motion(scene)
    a, om, ph = 0.05, 3.0, math.radians(20.0)
    th0, omp, php = math.radians(10.0), 2.5, math.radians(40.0)
    for t in (0.0, 0.3, 2.2):
        x, xd, xdd = (float(v) for v in motion.surge_kinematics(jnp.asarray(t)))
        assert abs(x - a * math.sin(om * t + ph)) < 1e-14
        assert abs(xd - a * om * math.cos(om * t + ph)) < 1e-13
        assert abs(xdd + a * om**2 * math.sin(om * t + ph)) < 1e-12
        th, thd, thdd = (float(v) for v in motion.pitch_kinematics(jnp.asarray(t)))
        assert abs(thdd + th0 * omp**2 * math.sin(omp * t + php)) < 1e-12


def test_start_from_rest_and_ramp():
    scene = make_scene(surge={"amplitude": 0.03, "period": 1.3, "start": "rest"})
    motion = make_motion(scene)
    x, xd, xdd = (float(v) for v in motion.surge_kinematics(jnp.asarray(0.0)))
    assert x == 0.0 and abs(xd) < 1e-15
    assert abs(xdd + 0.03 * (2 * math.pi / 1.3) ** 2) < 1e-12   # x = A (cos wt - 1)
    ramped = make_motion(make_scene(surge={"amplitude": 0.03, "period": 1.3, "ramp": 0.5},
                                    run={"duration": 1.0}))
    v = jax.vmap(ramped.surge_kinematics)(jnp.asarray([0.0, 0.25, 0.6]))
    assert float(v[0][0]) == 0.0 and float(v[1][0]) == 0.0          # no jump at t = 0
    np.testing.assert_allclose(float(v[0][2]), 0.03 * math.sin(2 * math.pi * 0.6 / 1.3), rtol=1e-12)


def test_no_pitch_force_is_uniform():
    motion = make_motion(make_scene(surge={"amplitude": 0.03, "period": 1.3}))
    assert motion.pitch is None
    pos = jnp.asarray(np.random.default_rng(2).uniform(0, 1, (10, 2)))
    f = body_force(motion, jnp.asarray(0.4), pos, jnp.ones_like(pos))
    assert np.allclose(np.asarray(f), np.asarray(f[0]))
    assert abs(float(f[0, 1]) + 9.81) < 1e-15
