"""Irregular motion (jaxslosh.motion.spectrum) and ensemble statistics
(jaxslosh.studies.statistics): the random-phase sum realises the spectrum's variance and
peak, the modal ensemble RMS matches the spectral prediction within its sampling error, an
ensemble over seeds is one compiled batch, and its statistics reach results.h5 and the plot."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

from jaxslosh.modal import modal_basis, output_times, solve_modal
from jaxslosh.motion import make_motion, spectral_density
from jaxslosh.motion.spectrum import components
from jaxslosh.scene import SceneError, load_scene, sweep_cases
from jaxslosh.studies.statistics import crests, exceedance

CONFIG = "configs/irregular_ensemble.toml"


def test_components_realise_the_spectrum():
    """sum a_k^2 / 2 = m0 = (A_s / 2)^2 exactly; the largest component sits at the peak bin;
    a seed gives the same phases every time, another seed others."""
    a, w, phi, dw = components(0.02, 3.0, 3.3, 256, (0.5, 3.0), seed=7)
    assert 0.5 * np.sum(a**2) == pytest.approx(0.01**2, rel=1e-12)
    assert abs(w[np.argmax(a)] - 3.0) <= dw
    assert np.array_equal(phi, components(0.02, 3.0, 3.3, 256, (0.5, 3.0), seed=7)[2])
    assert not np.allclose(phi, components(0.02, 3.0, 3.3, 256, (0.5, 3.0), seed=8)[2])
    # gamma = 1 is Pierson-Moskowitz: a broader peak than JONSWAP's 3.3
    pm = spectral_density(w, 3.0, 1.0)
    js = spectral_density(w, 3.0, 3.3)
    assert js.max() / js.sum() > pm.max() / pm.sum()


def test_rate_bounds_bound_the_motion():
    """The phase-independent bounds of |q'| and |q''| (which fix one dt for every seed) hold
    along the motion (autodiff over 40 s)."""
    scene = load_scene(CONFIG, {"sweep": None})
    q = make_motion(scene, dtype=jnp.float64).surge
    bound_rate, bound_acc = make_motion(scene).surge.rate_bounds()
    t = jnp.linspace(0.0, 40.0, 4001)
    rate = jax.vmap(jax.grad(q))(t)
    acc = jax.vmap(jax.grad(jax.grad(q)))(t)
    assert float(jnp.max(jnp.abs(rate))) <= bound_rate
    assert float(jnp.max(jnp.abs(acc))) <= bound_acc
    assert float(q(jnp.asarray(0.0))) == 0.0     # the ramp starts the tank from rest


def _transfer(basis, x, xi, omega):
    """Linear elevation at x (tank frame, m from the centre) per unit surge displacement."""
    om = np.asarray(omega)[..., None]
    return np.sum(basis.P * om**2 * np.sin(basis.k * x)
                  / (basis.omega**2 - om**2 + 2j * xi * basis.omega * om), axis=-1)


def test_modal_ensemble_rms_matches_the_spectral_prediction():
    """32 seeds of the ensemble scene in linear modal theory (xi = 0.05, 80 s, statistics after
    20 s, when the start-up transient has decayed by exp(-xi omega1 20) = 2e-2): the ensemble
    mean square elevation at the probe equals int |H|^2 S d omega within 3 standard errors of
    the ensemble mean (the standard error, from the scatter of the 32 cases' mean squares, is
    4.5 % of it; the discrete sum over the 128 components differs from the integral by 1e-5)."""
    n, t0 = 32, 20.0
    scene = load_scene(CONFIG, {"model": "linear", "modal.damping": 0.05, "run.duration": 80.0,
                                "sweep": None})
    times = output_times(scene)
    x = scene.probes.x[0] - scene.tank.length / 2
    basis = modal_basis(scene.tank.length, scene.fluid.depth, scene.fluid.gravity, 10)
    shape = jnp.asarray(np.sin(basis.k * x))
    motions = [make_motion(scene.replace(**{"irregular_surge.seed": s}), dtype=jnp.float64)
               for s in range(n)]
    stacked = jax.tree.map(lambda *m: jnp.stack(m), *motions)

    def elevation(motion):
        return solve_modal(scene, times, motion=motion, rtol=1e-7, atol=1e-9).zeta @ shape

    eta = np.asarray(jax.jit(jax.vmap(elevation))(stacked))
    mean_square = np.mean(eta[:, times >= t0] ** 2, axis=1)
    mean, se = mean_square.mean(), mean_square.std(ddof=1) / math.sqrt(n)
    table = scene.irregular_surge
    wp = scene.peak_frequency(table)
    lo, hi = table.band[0] * wp, table.band[1] * wp
    norm = (table.significant_amplitude / 2) ** 2 / quad(
        lambda w: spectral_density(w, wp, table.gamma), lo, hi, limit=400, points=[wp])[0]
    predicted = quad(lambda w: abs(_transfer(basis, x, 0.05, w)) ** 2 * norm
                     * spectral_density(w, wp, table.gamma), lo, hi, limit=400,
                     points=[wp, basis.omega[0]])[0]
    assert se < 0.08 * mean
    assert abs(mean - predicted) < 3 * se, (mean, predicted, se)


def test_an_ensemble_over_seeds_is_one_batch_with_one_time_step():
    from jaxslosh.sph.timestep import default_time_step
    from jaxslosh.studies.sweep import group_cases

    scene = load_scene(CONFIG)
    cases = sweep_cases(scene)
    assert len(cases) == 16 and len(group_cases(cases)) == 1
    assert len({default_time_step(c.scene) for c in cases}) == 1


def test_irregular_input_errors():
    from jaxslosh.scene import scene_from_dict, scene_to_dict

    data = scene_to_dict(load_scene(CONFIG, {"sweep": None}))
    data["irregular_surge"]["peak_period"] = 1.5      # and peak_frequency_ratio = 0.8
    with pytest.raises(SceneError, match="irregular_surge.peak_period: give exactly one"):
        scene_from_dict(data)
    # an override of one replaces the other, as for period | frequency | frequency_ratio
    scene = load_scene(CONFIG, {"irregular_surge.peak_period": 1.5, "sweep": None})
    assert scene.irregular_surge.peak_frequency_ratio is None
    with pytest.raises(SceneError, match=r"irregular_surge: \[surge\] and \[irregular_surge\]"):
        load_scene(CONFIG, {"surge.amplitude": 0.01, "surge.period": 1.3, "sweep": None})
    with pytest.raises(SceneError, match="irregular_surge.band"):
        load_scene(CONFIG, {"irregular_surge.band": [2.0, 1.0], "sweep": None})


def test_crests_and_exceedance():
    """Crests of a sine of amplitude 1 over 10 periods: 9 complete zero-up-crossing waves,
    each crest 1; the exceedance of a Rayleigh sample, fitted by the Weibull of the statistics,
    has shape k = 2 within 5 %."""
    t = np.linspace(0, 10, 10001)
    assert np.allclose(crests(t, np.sin(2 * math.pi * t - 0.1)), 1.0, atol=1e-4)
    assert crests(t, np.sin(2 * math.pi * t - 0.1)).size == 9
    from jaxslosh.studies.statistics import _weibull

    sample = np.random.default_rng(1).rayleigh(0.3, 4000)
    k, s = _weibull(sample)
    assert k == pytest.approx(2.0, rel=0.05) and s == pytest.approx(0.3 * math.sqrt(2), rel=0.05)
    x, q = exceedance(np.array([3.0, 1.0, 2.0]))
    assert list(x) == [1.0, 2.0, 3.0] and np.allclose(q, [0.75, 0.5, 0.25])


def test_sph_ensemble_sweep_writes_statistics_and_plots(tmp_path):
    """Four seeds of the ensemble scene at dx = 0.08 for 5 s (ramp 1 s) as one SPH batch:
    results.h5 gets statistics/ (pooled crests, per-case maxima, Weibull
    fit), the crests are those of each case's own series, and `jaxslosh plot` draws the
    exceedance plot."""
    import h5py

    import jaxslosh
    from jaxslosh import cli

    out = tmp_path / "ens"
    scene = load_scene(CONFIG, {"numerics.dx": 0.08, "run.duration": 5.0,
                                "irregular_surge.ramp": 1.0,
                                "sweep.irregular_surge.seed": [0, 1, 2, 3]})
    jaxslosh.sweep(scene, out=out, progress=False)
    with h5py.File(out / "results.h5", "r") as f:
        g = f["statistics"]
        assert g.attrs["t_start"] == pytest.approx(1.0)
        max_crest = g["probes/max_crest"][()]
        pooled = g["probes/crests"][0]
        elevation = f["probes/elevation"][()]
        time = f["probes/time"][()]
        assert np.all(np.isfinite(g["probes/weibull"][()]))
        assert np.all(np.isfinite(g["sensors/peak"][()]))
    assert max_crest.shape == (4, 1)
    for c in range(4):
        assert max_crest[c, 0] == pytest.approx(crests(time, elevation[c, :, 0], 1.0).max())
    assert np.sum(np.isfinite(pooled)) >= 4
    (out / "exceedance.png").unlink()
    assert cli.main(["plot", str(out)]) == 0
    assert (out / "exceedance.png").stat().st_size > 10_000
