"""End to end: the CLI and the Python API run the same scene to the same results.h5 layout."""

import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

import jaxslosh
from jaxslosh.output.results import load_results

CONFIG = Path(__file__).parents[1] / "configs" / "faltinsen_T1.3.toml"
# dx = 0.05 (~400 fluid particles), 0.4 s: seconds, enough to exercise every output path.
QUICK = ["numerics.dx=0.05", "run.duration=0.4", "run.snapshot_interval=0.2",
         "numerics.dtype=\"float64\""]


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli")
    # The installed console script, as a user types it (python -m jaxslosh where not on PATH).
    script = Path(sys.executable).parent / "jaxslosh"
    cmd = [str(script)] if script.is_file() else [sys.executable, "-m", "jaxslosh"]
    args = [*cmd, "run", str(CONFIG), "--out", str(out), "--quiet"]
    for q in QUICK:
        args += ["--set", q]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return out, proc


def test_results_layout(cli_run):
    out, proc = cli_run
    assert (out / "probes.png").stat().st_size > 10_000
    assert "RMS error" in proc.stdout
    with h5py.File(out / "results.h5") as f:
        t = f["probes/time"][()]
        assert t.shape == (21,) and t[0] == 0.0 and abs(t[-1] - 0.4) < 1e-9
        assert f["probes/x"][()].tolist() == [0.05]
        assert f["probes/elevation"].shape == (21, 1)
        assert f["sensors/time"].shape == (21,)
        assert f["sensors/position"].shape == (2, 2)
        assert f["sensors/pressure"].shape == (21, 2)
        assert f["walls/position"].shape[1] == 2
        assert f["fluid/centre_of_mass"].shape == (21, 2) and f["fluid/time"].shape == (21,)
        snaps = sorted(f["snapshots"])
        assert len(snaps) == 3  # t = 0, 0.2, 0.4
        nf = int(f.attrs["n_fluid"])
        for s in snaps:
            g = f["snapshots"][s]
            assert g["position"].shape == (nf, 2) and g["velocity"].shape == (nf, 2)
            assert g["density"].shape == (nf,) and g["pressure"].shape == (nf,)
        assert [f["snapshots"][s].attrs["time"] for s in snaps] == pytest.approx([0, 0.2, 0.4])
        assert f.attrs["model"] == "sph" and f.attrs["status"] == "completed"
        assert f.attrs["jaxslosh_version"] == jaxslosh.__version__
        # The stored scene is the resolved one, with the overrides applied, and loads back.
        cfg = out / "resolved.toml"
        cfg.write_text(f.attrs["config_toml"])
    scene = jaxslosh.load_scene(cfg)
    assert scene.numerics.dx == 0.05 and scene.run.duration == 0.4


def test_python_api_gives_the_same_results(cli_run, tmp_path):
    out, _ = cli_run
    overrides = dict(q.split("=", 1) for q in QUICK)
    overrides = {k: (float(v) if k != "numerics.dtype" else "float64")
                 for k, v in overrides.items()}
    scene = jaxslosh.load_scene(CONFIG, overrides)
    res = jaxslosh.run(scene, out=tmp_path, progress=False)
    ref = load_results(out)
    np.testing.assert_array_equal(res.elevation, ref.elevation)
    np.testing.assert_array_equal(res.pressure, ref.pressure)
    assert (tmp_path / "probes.png").is_file()


def test_sensor_reads_hydrostatic_pressure_at_start(cli_run):
    out, _ = cli_run
    res = load_results(out)
    # Side-wall sensors at z = 0.3 m under 0.6 m of still water: rho g (d - z) at t = 0.
    expected = 1000 * 9.81 * 0.3
    assert np.allclose(res.pressure[0], expected, rtol=0.03)


@pytest.mark.parametrize("when", ["at start", "mid-run"])
def test_overflow_is_recovered_and_changes_nothing(tmp_path, when):
    import jax.numpy as jnp

    from jaxslosh.studies.run import make_simulation

    # skin 0.5 dx: with the list radius it gives, the crowding of the first 0.4 s outgrows the
    # still lattice's densest row (with the default 0.35 it takes longer).
    overrides = {"numerics.dx": 0.05, "run.duration": 0.4, "numerics.dtype": "float64",
                 "numerics.skin": 0.5}
    scene = jaxslosh.load_scene(CONFIG, overrides)
    if when == "at start":
        capacity = 8                       # far too small for the initial lattice
    else:
        # Exactly the initial maximum occupancy: the first compression of the moving fluid
        # overflows it part-way through the run (at t = 0.1 s here).
        system = make_simulation(scene).system
        pos = system.all_positions(system.initial_position)
        nbrs = system.neighbors.allocate(pos)
        capacity = int(jnp.max(jnp.sum(nbrs.idx < pos.shape[0], axis=1)))
    normal = jaxslosh.run(scene, out=tmp_path / "a", progress=False, plot=False)
    forced = jaxslosh.run(scene, out=tmp_path / "b", progress=False, plot=False,
                          neighbor_capacity=capacity)
    assert forced.attrs["neighbor_reallocations"] >= 1
    assert forced.attrs["neighbor_capacity"] > capacity
    # A dropped pair would change the physics; a recomputed chunk gives the same numbers.
    np.testing.assert_allclose(forced.elevation, normal.elevation, atol=1e-12)
    np.testing.assert_allclose(forced.pressure, normal.pressure, rtol=1e-10, atol=1e-8)


def test_blow_up_stops_with_step_time_and_cause_and_keeps_the_data(tmp_path):
    # Resonant surge of 0.25 m with c0 = sqrt(g d) / 0.3 = 8 m/s: the flow reaches the sound
    # speed and the weak-compressibility assumption breaks within about a second.
    overrides = {"numerics.dx": 0.05, "run.duration": 6.0, "numerics.sound_speed": 8.09,
                 "surge.amplitude": 0.25, "surge.frequency_ratio": 1.0, "numerics.cfl": 0.5,
                 "tank.ceiling": True, "run.sound_speed_raises": 0}
    scene = jaxslosh.load_scene(CONFIG, overrides)
    # It stops at the first of the health rules it breaks (jaxslosh.engine.health): the
    # density error, or the effective CFL number dt (c0 + |v|) / h past the edge 0.5.
    with pytest.raises(jaxslosh.SimulationError,
                       match=r"step \d+, t = [\d.]+ s: (density|the effective CFL)") as e:
        jaxslosh.run(scene, out=tmp_path, progress=False, plot=False)
    res = load_results(tmp_path)
    assert res.status.startswith("failed: step")
    t_fail = float(str(e.value).split("t = ")[1].split(" s")[0])
    # Everything up to the failure was written, nothing after it.
    assert abs(res.probe_time[-1] - t_fail) < 1e-9 and len(res.probe_time) > 10
    assert np.all(np.isfinite(res.elevation))
    # The message points to the last good checkpoint: a healthy state before the failure.
    from jaxslosh.engine.checkpoint import load_checkpoint

    assert f"last good checkpoint is {tmp_path / 'checkpoint.h5'}" in str(e.value)
    ckpt = load_checkpoint(tmp_path)
    assert ckpt.time < t_fail
    assert np.all(ckpt.series["health/max_density_error"] <= 0.2)
    assert np.all(np.isfinite(ckpt.state["position"]))


def test_runaway_neighbour_growth_stops_with_its_cause(tmp_path, monkeypatch):
    """A list that must keep growing (clumping particles, or NaN positions piling into one
    cell) stops the run instead of reallocating without bound. Forced here by allowing no
    growth at all over the first capacity, with the capacity that overflows at t = 0.1 s."""
    import jax.numpy as jnp

    from jaxslosh.engine import host
    from jaxslosh.studies import run as driver

    scene = jaxslosh.load_scene(CONFIG, {"numerics.dx": 0.05, "run.duration": 0.4,
                                         "numerics.dtype": "float64", "numerics.skin": 0.5})
    system = driver.make_simulation(scene).system
    pos = system.all_positions(system.initial_position)
    nbrs = system.neighbors.allocate(pos)
    capacity = int(jnp.max(jnp.sum(nbrs.idx < pos.shape[0], axis=1)))
    monkeypatch.setattr(host, "MAX_NEIGHBOR_GROWTH", 1.0)
    with pytest.raises(jaxslosh.SimulationError, match=r"step \d+, t = .*clumping") as e:
        jaxslosh.run(scene, out=tmp_path, progress=False, plot=False,
                     neighbor_capacity=capacity)
    assert "last good checkpoint" in str(e.value)
    assert load_results(tmp_path).status.startswith("failed: step")
