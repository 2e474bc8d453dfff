"""Stress scenes: the coarse resonance run stays healthy, and its energy budget and impact
sensors obey the identities they are built on.

configs/stress/resonance.toml (surge at exactly omega1, open tank with 1.6 m walls) at
dx = 0.04 (645 fluid particles) for 4 s: about two and a half periods of growth, the wave at
the wall already ~4x its linear amplitude at 0.9 omega1, but coarse enough to run in ~20 s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import jaxslosh
from jaxslosh.output.results import load_results

CONFIG = Path(__file__).parents[1] / "configs" / "stress" / "resonance.toml"


@pytest.fixture(scope="module")
def resonance(tmp_path_factory):
    scene = jaxslosh.load_scene(CONFIG, {"numerics.dx": 0.04, "run.duration": 4.0,
                                         "run.snapshot_interval": 0.0})
    out = tmp_path_factory.mktemp("resonance")
    jaxslosh.run(scene, out=out, progress=False, plot=False)
    return load_results(out)


def test_coarse_resonance_stays_finite_with_every_particle_in_the_tank(resonance):
    h = resonance.health
    assert resonance.status == "completed"
    assert np.all(h["finite"] == 1)
    assert np.all(h["particles_outside"] == 0)      # none across a wall line, ever
    assert np.all(h["particles_lost"] == 0)
    assert h["max_density_error"].max() < 0.03      # weakly compressible: Mach 0.1 -> ~1 %
    assert np.all(np.isfinite(resonance.elevation))
    # it is resonating: at omega1 the linear wall wave grows like t (from rest), 1.9x here
    eta = resonance.elevation[:, 0]
    t = resonance.probe_time
    assert np.abs(eta[t > 3.0]).max() > 1.5 * np.abs(eta[(t > 1.0) & (t < 2.0)]).max()


def test_energy_budget_closes(resonance):
    import h5py

    with h5py.File(resonance.path, "r") as f:
        e = {k: f["energy"][k][()] for k in f["energy"]}
    work = e["tank_work"]
    scale = np.abs(work).max()
    assert scale > 1.0                                # J/m: the tank does work on the liquid
    # d(KE + PE)/dt = P_tank + P_pressure - D holds exactly for the semi-discrete equations
    # (jaxslosh/sph/energy.py): what is left is the leap-frog error, O(dt^2) over the run.
    assert np.abs(e["integration_error"]).max() < 1e-3 * scale
    # Artificial viscosity only dissipates: D(t) never decreases.
    assert np.all(np.diff(e["dissipation"]) >= -1e-9 * scale)
    assert e["dissipation"][-1] > 0
    # The density diffusion (the default antuono form) only smooths: the compression energy
    # it adds is negative, and it is booked apart from the residual.
    assert e["diffusion_work"][-1] < 0
    assert np.all(e["spray_work"] <= 0)
    # With the compression energy and those two corrections, the budget closes up to the
    # wall-particle model's exchange (pressure work against interpolated wall pressures,
    # eq. 17): a few % here.
    assert np.abs(e["residual"]).max() < 0.1 * scale


def test_every_step_sensor_peaks_bound_the_sampled_pressure(resonance):
    import h5py

    with h5py.File(resonance.path, "r") as f:
        peak, when = f["sensors/peak_pressure"][()], f["sensors/peak_time"][()]
    t = resonance.sensor_time
    # each output interval's peak includes its last step, the sampled one: the same formula
    # compiled in two places, equal to float32 round-off of the pressures summed (measured:
    # up to 2.4e-4 Pa; 1 ulp at the deepest sensor's 2.9 kPa)
    round_off = 2e-6 * np.abs(resonance.pressure).max()
    assert np.all(peak >= resonance.pressure - round_off)
    # and was reached inside that interval
    assert np.all(when[1:] <= t[1:, None] + 1e-9)
    assert np.all(when[1:] > t[:-1, None] - 1e-9)
    k = np.argmax(peak, axis=0)
    np.testing.assert_allclose(resonance.attrs["peak_pressure"],
                               peak[k, np.arange(peak.shape[1])])
