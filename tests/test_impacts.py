"""Impact metrics (jaxslosh.studies.impacts) on a synthetic series with known impacts, and the
sensor face model (jaxslosh.sph.probes.face_nodes): a face average of a linear pressure field is
its centre value."""

import numpy as np
import pytest

from helpers import make_scene
from jaxslosh.engine.program import case_inputs
from jaxslosh.sph.probes import face_nodes
from jaxslosh.studies.impacts import (
    block_series,
    find_impacts,
    impact_metrics,
    pre_impact_swing,
    series_rms,
)
from jaxslosh.studies.run import make_simulation

IMPACTS = [(1.0, 3000.0, 0.010, 400.0), (2.5, 4000.0, 0.020, 600.0), (4.0, 2000.0, 0.004, 500.0)]


def _synthetic(dt=1e-4):
    """A slow 350 Pa hump at 0.5 s, then triangles (time, peak P, half-base b) each followed
    by a plateau L from t + 0.05 to t + 0.3 s, sampled every dt (an every-step series)."""
    t = np.arange(0.0, 5.0, dt)
    p = 350.0 * np.exp(-(((t - 0.5) / 0.1) ** 2))
    for tk, peak, b, level in IMPACTS:
        p = np.maximum(p, peak * np.clip(1 - np.abs(t - tk) / b, 0, None))
        p = np.where((t > tk + 0.05) & (t < tk + 0.3), level, p)
    return t, p


def test_impact_metrics_of_known_impacts():
    t, p = _synthetic()
    tb, mean, peak = block_series(t, p, 1e-3)
    assert len(tb) == 5000 and np.all(peak >= mean)
    found = impact_metrics(tb, peak, threshold=1000.0)
    assert len(found) == len(IMPACTS)
    for imp, (tk, pk, b, level) in zip(found, IMPACTS, strict=True):
        assert abs(imp.arrival - tk) <= 1e-3                    # within one block
        assert imp.peak == pytest.approx(pk, rel=0.01)          # a sample sits on the apex
        # above half the peak for b seconds, with the impulse 0.75 P b of the top half
        assert abs(imp.duration_above_half - b) <= 2e-3
        assert imp.impulse == pytest.approx(0.75 * pk * b, rel=0.15, abs=0.75 * pk * 1e-3)
        assert imp.plateau == pytest.approx(level, rel=1e-9)
    # on the every-step series itself the impulse is exact to the trapezoidal rule
    fine = impact_metrics(t, p, threshold=1000.0)
    for imp, (_, pk, b, _) in zip(fine, IMPACTS, strict=True):
        assert imp.impulse == pytest.approx(0.75 * pk * b, rel=0.02)
    assert pre_impact_swing(tb, peak, threshold=1000.0) == pytest.approx(350.0, rel=1e-3)


@pytest.mark.parametrize("spike_time,spike_peak", [(2.2, 5000.0), (2.35, 6000.0)],
                         ids=["droplet_0.3s_ahead", "droplet_0.15s_ahead"])
def test_a_spike_on_a_dry_wall_is_not_an_impact_with_min_plateau(spike_time, spike_peak):
    """A 1 ms spike with the wall dry after it (a droplet) before the second impact: without
    min_plateau it is the largest peak within the separation and hides that impact; with
    min_plateau = 200 Pa (the impacts' plateaus are 400-600 Pa) the three impacts are found
    as without the spike, and the swing is unchanged. 0.3 s ahead, the mean 0.1-0.2 s after
    the spike is the dry wall's; 0.15 s ahead (as the SPH run of SPHERIC Test 10 showed) it
    is the wave's own plateau, so the plateau test alone lets it through and only the wall
    dry in the 0.1 s after it rejects it."""
    t, p = _synthetic()
    p = np.maximum(p, spike_peak * np.clip(1 - np.abs(t - spike_time) / 5e-4, 0, None))
    tb, mean, peak = block_series(t, p, 1e-3)
    plain = impact_metrics(tb, peak, threshold=1000.0)
    assert [round(i.arrival, 2) for i in plain] == [1.0, spike_time, 4.0]
    wets = impact_metrics(tb, peak, threshold=1000.0, min_plateau=200.0)
    assert [i.arrival for i in wets] == pytest.approx([tk for tk, *_ in IMPACTS], abs=1e-3)
    assert [i.peak for i in wets] == pytest.approx([pk for _, pk, *_ in IMPACTS], rel=0.01)
    assert pre_impact_swing(tb, peak, 1000.0, min_plateau=200.0) == pytest.approx(350.0,
                                                                                 rel=1e-3)


def test_a_peak_without_a_plateau_window_is_not_an_impact_with_min_plateau():
    """A wet-looking peak 0.09 s before the series ends: its plateau window (0.1-0.2 s after)
    holds no sample, so with min_plateau the wall cannot be shown wet and it is not counted
    (a nan plateau must not pass the test); without min_plateau it is an impact."""
    t = np.arange(0.0, 0.94, 1e-3)
    p = np.where(t > 0.85, 500.0, 0.0)
    p[850] = 3000.0
    assert find_impacts(t, p, 1000.0).tolist() == [850]
    assert find_impacts(t, p, 1000.0, min_plateau=200.0).tolist() == []


def test_block_series_and_rms():
    t = np.arange(0, 0.01, 1e-4)                 # 10 blocks of 10 samples of a ramp
    tb, mean, peak = block_series(t, t, 1e-3)
    np.testing.assert_allclose(tb, (np.arange(10) + 0.5) * 1e-3)
    np.testing.assert_allclose(mean, np.arange(10) * 1e-3 + 4.5e-4, rtol=1e-9)
    np.testing.assert_allclose(peak, np.arange(10) * 1e-3 + 9e-4, rtol=1e-9)
    assert series_rms(t, t + 2.0, t, t) == pytest.approx(2.0)
    with pytest.raises(ValueError, match="block_series"):
        block_series(t, t[:-1])


def test_face_average_of_a_linear_field_is_the_centre_value():
    nodes, w = face_nodes([[0.0, 0.15], [0.4, 0.0]], face=0.04, side=[True, False])
    assert nodes.shape == (2, 5, 2) and w.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(nodes[0, :, 0], 0.0)          # along z on the side wall
    np.testing.assert_allclose(nodes[1, :, 1], 0.0)          # along x on the bottom
    for a, b in [(1000.0, -9810.0), (5.0, 3.0)]:
        linear = a + b * nodes[..., 1] + 2 * b * nodes[..., 0]
        np.testing.assert_allclose(linear @ w, a + b * np.array([0.15, 0.0])
                                   + 2 * b * np.array([0.0, 0.4]), rtol=1e-12)
    # a quadratic gives the circular face's chord-weighted mean: <s^2> = D^2 / 16
    s = nodes[0, :, 1] - 0.15
    assert (s**2) @ w == pytest.approx(0.04**2 / 16, rel=1e-9)


def test_face_sensor_reads_the_hydrostatic_pressure_of_its_centre():
    """The still-water wall pressure is linear in z: the face reading (D = 0.05 m, 5 nodes)
    equals the point reading at the centre within the kernel interpolation's own variation
    (measured 1e-7) and both are rho g (d - z) within 2 % (measured 0.008 %), at t = 0."""
    readings = {}
    for face in (0.0, 0.05):
        scene = make_scene(sensors={"positions": [[0.0, 0.1]], "face": face})
        sim = make_simulation(scene)
        inputs = case_inputs(scene, sim.system)
        nbrs = sim.system.neighbors.allocate(sim.system.all_positions(inputs.position))
        state = sim.init(inputs, nbrs)
        readings[face] = float(sim.sensor_pressure(inputs, state)[0])
    hydro = 1000.0 * 9.81 * (0.3 - 0.1)
    assert readings[0.0] == pytest.approx(hydro, rel=0.02)
    assert readings[0.05] == pytest.approx(readings[0.0], rel=1e-4)


def test_a_face_past_the_end_of_its_wall_is_rejected():
    from jaxslosh.scene import SceneError

    with pytest.raises(SceneError, match="sensors.face"):
        make_scene(sensors={"positions": [[0.0, 0.01]], "face": 0.05})


def test_runs_write_the_block_mean_and_max_of_every_step(tmp_path):
    """sensors/mean_pressure and sensors/peak_pressure are the mean and the maximum of the
    every-step readings of each output interval: with output_interval = 1 ms, an experiment's
    1 ms block mean and block max. Still water, 0.06 s: mean <= peak in every block, and the
    block mean is within the acoustic noise (2 %) of the reading at the block's end."""
    import jaxslosh

    scene = make_scene(sensors={"positions": [[0.0, 0.1]]},
                       run={"duration": 0.06, "output_interval": 0.001})
    res = jaxslosh.run(scene, out=tmp_path, progress=False, plot=False)
    assert res.mean_pressure.shape == res.peak_pressure.shape == res.pressure.shape
    assert np.all(res.mean_pressure <= res.peak_pressure + 1e-9)
    np.testing.assert_allclose(res.mean_pressure[1:], res.pressure[1:], rtol=0.02)
    np.testing.assert_array_equal(res.mean_pressure[0], res.pressure[0])


def test_impacts_from_the_command_line(tmp_path):
    """`jaxslosh impacts DIR` reads a run's sensor (its every-step block maxima) and prints
    the table (its rows: tests above); the still-water run has none above 5 kPa and says so; a
    bad sensor index is a one-line error."""
    import subprocess
    import sys

    import jaxslosh

    scene = make_scene(sensors={"positions": [[0.0, 0.1]]},
                       run={"duration": 0.04, "output_interval": 0.002})
    jaxslosh.run(scene, out=tmp_path, progress=False, plot=False)
    cmd = [sys.executable, "-m", "jaxslosh", "impacts", str(tmp_path)]
    ok = subprocess.run([*cmd, "--threshold", "5000"], capture_output=True, text=True,
                        timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert "no impact above 5000 Pa" in ok.stdout
    bad = subprocess.run([*cmd, "--threshold", "1000", "--sensor", "3"], capture_output=True,
                         text=True, timeout=120)
    assert bad.returncode == 2 and "sensor 3" in bad.stderr


def test_a_run_against_its_own_pressure_record(tmp_path):
    """[pressure_record]: a record made of a run's own sensor blocks (written in mbar, with a
    column to ignore, as the SPHERIC file is laid out) compares with the same run as equal:
    the same impact at the same time (error 0), the same peak (1e-6 relative: the file's
    digits), inside a band centred on it, block-mean RMS ~ 0, the same swing. A band of the
    wrong length, an unknown column and a sensor that does not exist are rejected before any
    compute; `jaxslosh impacts DIR` prints the comparison and `jaxslosh plot DIR` draws it."""
    import subprocess
    import sys

    import jaxslosh
    from helpers import make_scene_dict
    from jaxslosh.output.plot import plot_results
    from jaxslosh.scene import SceneError, scene_from_dict
    from jaxslosh.studies.impacts import compare_with_record, run_blocks

    sections = dict(surge={"amplitude": 0.01, "frequency_ratio": 1.0, "start": "rest"},
                    sensors={"positions": [[0.0, 0.25]]},
                    run={"duration": 0.3, "output_interval": 0.002})
    first = jaxslosh.run(make_scene(**sections), out=tmp_path / "a", progress=False,
                         plot=False)
    t, peak, mean = run_blocks(first, 0)
    record = tmp_path / "record.txt"
    rows = "\n".join(f"{a:.6f}\t{m / 100:.9e}\t0\t{p / 100:.9e}" for a, m, p in
                     zip(t, mean, peak, strict=True))
    record.write_text("time\tmean\tangle\tmax\n" + rows + "\n")
    threshold = 0.5 * (peak.max() + np.median(peak))
    table = {"file": str(record), "columns": ["t", "mean", "", "max"], "unit": "mbar",
             "threshold": float(threshold), "separation": 1.0,
             "band_mean": [float(peak.max())], "band_sd": [1.0]}
    data = make_scene_dict(**sections, pressure_record=table)
    run_dir = tmp_path / "b"
    jaxslosh.run(scene_from_dict(data), out=run_dir, progress=False, plot=False)
    c = compare_with_record(run_dir)
    assert len(c.rows) == 1 and len(c.simulated) == 1
    row = c.rows[0]
    assert row["arrival_error_s"] == 0.0
    np.testing.assert_allclose(row["peak_pa"], row["measured_peak_pa"], rtol=1e-6)
    assert row["peak_in_band"]
    assert c.block_mean_rms < 1e-4 * np.abs(mean).max()
    np.testing.assert_allclose(c.swing[0], c.swing[1], rtol=1e-6)
    png, _ = plot_results(run_dir)
    assert png.is_file()
    out = subprocess.run([sys.executable, "-m", "jaxslosh", "impacts", str(run_dir)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "record.txt (the scene's [pressure_record])" in out.stdout and " yes " in out.stdout
    for key, value, message in (("band_sd", [1.0, 2.0], "one value per band_mean"),
                                ("columns", ["t", "max", "peak"], "unknown column names"),
                                ("sensor", 1, "must index one of the 1 sensors")):
        bad = make_scene_dict(**sections, pressure_record={**table, key: value})
        with pytest.raises(SceneError, match=f"pressure_record.{key}: .*{message}"):
            scene_from_dict(bad)


def _sensor_reading(partial_wetting, droplet=False):
    """Sensors on the left wall at z = 0.15 (submerged) and z = 0.5 (dry, 0.2 m above the
    surface), at t = 0; with ``droplet`` one top-row particle is moved 1 h off the dry sensor."""
    import dataclasses

    import jax.numpy as jnp

    scene = make_scene(sensors={"positions": [[0.0, 0.15], [0.0, 0.5]],
                                "partial_wetting": partial_wetting})
    sim = make_simulation(scene)
    inputs = case_inputs(scene, sim.system)
    if droplet:
        pos = np.array(inputs.position)
        pos[np.argmax(pos[:, 1])] = [scene.smoothing_length, 0.5]
        inputs = dataclasses.replace(inputs, position=jnp.asarray(pos))
    nbrs = sim.system.neighbors.allocate(sim.system.all_positions(inputs.position))
    state = sim.init(inputs, nbrs)
    return np.asarray(sim.sensor_pressure(inputs, state))


def test_partial_wetting_reads_a_wet_wall_as_it_is_and_a_lone_droplet_by_its_share():
    """A submerged wall sensor reads the same either way (its kernel sum is a wetted wall's);
    a lone particle at 1 h from a dry sensor reads its own (carried) pressure in full without
    the rule (eq. 17's average of one particle) and with it the share
    W(h) / (WETTED_SHARE sum_wall W) of it (0.17 here: W(h) = e^-1 / (pi h^2), a wetted wall
    ~ half a full support)."""
    from jaxslosh.sph.boundaries import WETTED_SHARE, wetted_wall_weight
    from jaxslosh.sph.kernels import kernel_from_r2

    for droplet in (False, True):
        plain, wetted = _sensor_reading(False, droplet), _sensor_reading(True, droplet)
        assert wetted[0] == pytest.approx(plain[0], rel=1e-6)
    scene = make_scene()
    sim = make_simulation(scene)
    h, spacing = scene.smoothing_length, sim.system.spacing
    share = float(kernel_from_r2(h * h, h)) / (
        WETTED_SHARE * float(wetted_wall_weight(spacing, h, 4 * h)))
    assert 0.1 < share < 0.25
    assert plain[1] > 0 and wetted[1] == pytest.approx(share * plain[1], rel=1e-3)
