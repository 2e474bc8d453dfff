"""The compensated drift (numerics.compensated_drift, jaxslosh.sph.integrate): in float32 the
drifts of positions and densities are Kahan sums, so their round-off does not accumulate.

Why it matters: a density of ~1000 kg/m^3 has a float32 spacing of 6.1e-5 kg/m^3 and in slow
flow one step's drift dt drho/dt is a few of those units, so plain float32 loses a sizeable
share of every increment; the losses grow over the steps into a density and position noise
that float64 does not have (measured: benchmarks/still_water.py, docs/models.md)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxslosh
from helpers import make_scene
from jaxslosh.sph.integrate import compensated_sum


def test_compensated_sum_keeps_increments_below_the_rounding_in_a_compiled_loop():
    """10^4 increments of 1e-5 kg/m^3 on 1000 kg/m^3: each is a sixth of float32's spacing
    there (6.1e-5), so the plain sum never moves, while the compensated one ends at 1000.1
    within one spacing (the stored value is one rounding from the exact sum). Run as a
    compiled loop, so that an algebraic simplification of (s - value) - y by the compiler
    would show."""
    steps, increment = 10_000, jnp.float32(1e-5)

    @jax.jit
    def run():
        def body(_, carry):
            plain, value, rounding = carry
            value, rounding = compensated_sum(value, increment, rounding)
            return plain + increment, value, rounding
        start = jnp.float32(1000.0)
        return jax.lax.fori_loop(0, steps, body, (start, start, jnp.float32(0.0)))

    plain, value, rounding = run()
    exact = 1000.0 + steps * 1e-5
    assert float(plain) == 1000.0                       # every increment rounded away
    assert abs(float(value) - exact) <= 6.2e-5          # one float32 spacing at 1000
    assert abs(float(value) - float(rounding) - exact) < 2e-6


def test_compensated_sum_without_rounding_is_the_plain_sum():
    value, rounding = compensated_sum(jnp.float32(1.0), jnp.float32(0.5), None)
    assert float(value) == 1.5 and rounding is None


@pytest.fixture(scope="module")
def final_states(tmp_path_factory):
    """The small test tank (384 fluid particles, dx 0.025) surged gently (1 mm at 0.7
    omega_1, a slow flow whose drifts are a few float32 units) for 0.4 s with the default
    density diffusion and spray rule, in float64 and in float32 with and without the
    compensation: the last snapshot of each."""
    tmp = tmp_path_factory.mktemp("rounding")
    out = {}
    for dtype, compensated in [("float64", True), ("float32", True), ("float32", False)]:
        scene = make_scene(surge={"amplitude": 0.001, "frequency_ratio": 0.7},
                           numerics={"dtype": dtype, "compensated_drift": compensated,
                                     "density_diffusion": "antuono", "spray_ambient": True},
                           run={"duration": 0.4, "output_interval": 0.02,
                                "snapshot_interval": 0.4, "checkpoint_interval": 0.0})
        res = jaxslosh.run(scene, out=tmp / f"{dtype}_{compensated}", progress=False,
                           plot=False)
        last = res.snapshot(-1)
        out[dtype, compensated] = {k: np.asarray(last[k], float)
                                   for k in ("position", "velocity", "density")}
    return out


def test_float32_with_compensation_follows_float64(final_states):
    """Measured (2026-12-24): RMS differences from float64 after 0.4 s (about 1,000 steps),
    compensated / plain float32: positions 6.5e-8 / 8.3e-7 m (one float32 spacing at 0.5 m
    against 14), velocities 5.5e-7 / 4.6e-6 m/s, densities 3.5e-5 / 1.5e-4 kg/m^3. What is
    left with the compensation is the rates' own float32 round-off. Asserted: the
    compensation removes at least two thirds of each (half of the density's)."""
    reference = final_states["float64", True]

    def rms(key, compensated):
        diff = final_states["float32", compensated][key] - reference[key]
        return float(np.sqrt(np.mean(diff * diff)))

    for key, share in (("position", 0.33), ("velocity", 0.33), ("density", 0.5)):
        assert rms(key, True) < share * rms(key, False), (key, rms(key, True), rms(key, False))
    assert rms("position", True) < 2e-7     # m: within about two float32 spacings at 0.5 m
