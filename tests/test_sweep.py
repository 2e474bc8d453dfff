"""Sweeps (issue 4): the [sweep] table, grouping, and batches that equal their cases run one
at a time, on one device or sharded over two."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

import jaxslosh
from helpers import make_scene_dict
from jaxslosh.scene import SceneError, scene_from_dict, sweep_cases
from jaxslosh.studies.sweep import SweepError, group_cases

ROOT = Path(__file__).parents[1]
COUPLED = ROOT / "configs" / "cuiliu_coupled.toml"
# dx = 0.06 (about 290 fluid particles) and 0.3 s: a few hundred steps with neighbour
# rebuilds, in seconds. float64, so that "equal" can mean 1e-12, not float32 noise.
QUICK = {"numerics.dx": 0.06, "run.duration": 0.3, "numerics.dtype": "float64",
         "run.snapshot_interval": 0.3}


def coupled(**overrides):
    return jaxslosh.load_scene(COUPLED, {**QUICK, **overrides})


# ---------------------------------------------------------------- the [sweep] table
def test_grid_and_zip_case_lists():
    grid = scene_from_dict(make_scene_dict(
        surge={"amplitude": 0.01, "frequency_ratio": 1.0},
        sweep={"surge": {"amplitude": [0.01, 0.02]}, "numerics.alpha": [0.01, 0.02, 0.05]}))
    cases = sweep_cases(grid)
    assert len(cases) == 6 and grid.sweep.mode == "grid"
    assert [c.scene.surge.amplitude for c in cases] == [0.01] * 3 + [0.02] * 3
    assert [c.scene.numerics.alpha for c in cases] == [0.01, 0.02, 0.05] * 2
    assert cases[4].label == "surge.amplitude=0.02 numerics.alpha=0.02"
    zipped = coupled()
    assert [c.scene.pitch.phase_deg for c in sweep_cases(zipped)] == [0, 0, 0, 90, 180]
    assert sweep_cases(zipped)[4].label == "coupled, 180 deg"


@pytest.mark.parametrize("sweep, message", [
    ({"surge.amplitude": [0.01], "numerics.alpha": [0.1, 0.2], "mode": "zip"},
     r"^sweep: mode = \"zip\" needs lists of equal length"),
    ({"surge.amplitud": [0.01]},
     r"^sweep\.surge\.amplitud: unknown key \(did you mean 'amplitude'"),
    ({"probes.x": [[0.1]]}, r"^sweep\.probes\.x: is not a scalar key"),
    ({"surge.amplitude": 0.01}, r"^sweep\.surge\.amplitude: must be a non-empty list"),
    ({"surge.amplitude": [0.01, "big"]}, r"^sweep\.surge\.amplitude\[1\]: must be a number"),
    ({"surge.amplitude": [0.01, 0.02], "labels": ["one"]}, r"^sweep\.labels: must be a list of 2"),
    ({"mode": "grid"}, r"^sweep: lists no parameter"),
    ({"fluid.depth": [0.3, 0.7]}, r"^sweep case 1 \(fluid\.depth=0\.7\): .*depth"),
])
def test_bad_sweeps_name_the_field(sweep, message):
    data = make_scene_dict(surge={"amplitude": 0.01, "frequency_ratio": 1.0}, sweep=sweep)
    with pytest.raises(SceneError, match=message):
        scene_from_dict(data)


def test_sweep_survives_the_toml_round_trip():
    from jaxslosh.scene import scene_to_toml

    scene = coupled()
    again = jaxslosh.scene.scene_from_dict(__import__("tomllib").loads(scene_to_toml(scene)))
    assert again.sweep == scene.sweep


def test_cases_group_by_what_changes_the_program():
    # Motion and viscosity are traced: one group. dx changes the particles: one group each.
    assert len(group_cases(sweep_cases(coupled()))) == 1
    scene = coupled().replace(sweep=None).replace(**{
        "sweep.numerics.dx": [0.06, 0.08], "sweep.pitch.phase_deg": [0.0, 90.0, 180.0]})
    groups = [[c.index for c in g] for g in group_cases(sweep_cases(scene))]
    assert groups == [[0, 1, 2], [3, 4, 5]]


# ---------------------------------------------------------------- batch == cases one by one
@pytest.fixture(scope="module")
def coupled_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    return jaxslosh.sweep(coupled(), out=out, progress=False), out


def test_batch_equals_its_cases_run_one_at_a_time(coupled_sweep, tmp_path):
    res, _ = coupled_sweep
    assert res.elevation.shape == (5, 16, 1) and res.pressure.shape == (5, 16, 2)
    assert list(res.cases["status"]) == ["completed"] * 5
    cases = sweep_cases(coupled())
    for k in (0, 1, 4):     # pure surge, pure pitch (no surge at all), coupled 180 deg
        one = jaxslosh.run(cases[k].scene, out=tmp_path / str(k), progress=False, plot=False)
        np.testing.assert_allclose(res.elevation[k], one.elevation, rtol=0, atol=1e-12)
        np.testing.assert_allclose(res.pressure[k], one.pressure, rtol=1e-10, atol=1e-8)
        for name in ("max_density_error", "max_speed"):
            np.testing.assert_allclose(res.health[name][k], one.health[name], rtol=1e-9)
        np.testing.assert_allclose(res.snapshot(-1, k)["position"], one.snapshot(-1)["position"],
                                   atol=1e-12)
    # The cases differ: a batch that ran one case five times would pass the above for k=0.
    assert np.ptp(np.max(res.elevation[:, :, 0], axis=1)) > 1e-3


def test_sweep_file_layout_and_loaders(coupled_sweep):
    res, out = coupled_sweep
    with h5py.File(out / "results.h5") as f:
        assert f["probes/elevation"].shape == (5, 16, 1)
        assert f["sensors/pressure"].shape == (5, 16, 2)
        assert f["health/max_density_error"].shape == (5, 16)
        assert list(f["cases/pitch.phase_deg"][()]) == [0, 0, 0, 90, 180]
        assert f["cases/label"][4].decode() == "coupled, 180 deg"
        assert f.attrs["status"] == "completed"
    assert (out / "sweep.png").stat().st_size > 10_000
    xr = pytest.importorskip("xarray")
    ds = res.to_xarray()
    assert isinstance(ds, xr.Dataset) and ds["elevation"].dims == ("case", "time", "probe")
    assert float(ds["pitch.phase_deg"][4]) == 180.0


def test_sweep_without_sensors(tmp_path):
    scene = coupled(**{"run.duration": 0.04, "sensors.positions": []})
    res = jaxslosh.sweep(scene, out=tmp_path, progress=False, plot=False)
    assert res.pressure.shape == (5, 3, 0) and np.all(np.isfinite(res.elevation))


def test_groups_of_different_resolution_equal_single_runs(tmp_path):
    scene = coupled(**{"run.duration": 0.1, "pitch.phase_deg": 90.0}).replace(sweep=None)
    scene = scene.replace(**{"sweep.numerics.dx": [0.06, 0.08]})
    res = jaxslosh.sweep(scene, out=tmp_path / "s", progress=False, plot=False)
    assert list(res.cases["group"]) == [0, 1]
    assert res.cases["n_fluid"][0] > res.cases["n_fluid"][1]
    for k, case in enumerate(sweep_cases(scene)):
        one = jaxslosh.run(case.scene, out=tmp_path / str(k), progress=False, plot=False)
        np.testing.assert_allclose(res.elevation[k], one.elevation, atol=1e-12)


def test_failed_case_keeps_its_rows_and_the_others_complete(tmp_path):
    # Case 1 is the deliberately unstable scene of test_run_output (resonant 0.25 m surge,
    # c0 = 8 m/s): it fails near t = 1.1 s; case 0 (0.005 m) must not notice.
    scene = jaxslosh.load_scene(ROOT / "configs/faltinsen_T1.3.toml", {
        "numerics.dx": 0.05, "run.duration": 1.6, "numerics.sound_speed": 8.09, "numerics.cfl": 0.5,
        "surge.frequency_ratio": 1.0, "tank.ceiling": True,
        "sweep.surge.amplitude": [0.005, 0.25]})
    with pytest.raises(SweepError, match=r"case 1 \(surge.amplitude=0.25\): step \d+, t = "):
        jaxslosh.sweep(scene, out=tmp_path, progress=False, plot=False)
    res = jaxslosh.load_results(tmp_path)
    assert res.cases["status"][0] == "completed"
    assert res.cases["status"][1].startswith("failed: step")
    assert np.all(np.isfinite(res.elevation[0]))
    written = np.isfinite(res.elevation[1, :, 0])
    n = int(written.sum())
    assert 10 < n < len(res.time) and written[:n].all()   # rows up to the failure, no more
    alone = jaxslosh.run(scene.replace(sweep=None, **{"surge.amplitude": 0.005}),
                         out=tmp_path / "alone", progress=False, plot=False)
    np.testing.assert_allclose(res.elevation[0], alone.elevation, atol=1e-5)


def test_batch_overflow_is_recovered_and_changes_nothing(coupled_sweep, tmp_path):
    res, _ = coupled_sweep
    forced = jaxslosh.sweep(coupled(), out=tmp_path, progress=False, plot=False,
                            neighbor_capacity=8)
    np.testing.assert_allclose(forced.elevation, res.elevation, atol=1e-12)


# ---------------------------------------------------------------- two devices
SHARDED = textwrap.dedent("""
    import sys, numpy as np, jax, jaxslosh
    assert len(jax.devices()) == 2, jax.devices()
    scene = jaxslosh.load_scene(sys.argv[1], {"numerics.dx": 0.06, "run.duration": 0.3,
                                              "numerics.dtype": "float64"})
    one = jaxslosh.sweep(scene, out=sys.argv[2] + "/one", progress=False, plot=False,
                         devices=jax.devices()[:1])
    two = jaxslosh.sweep(scene, out=sys.argv[2] + "/two", progress=False, plot=False)
    wide = jaxslosh.sweep(scene, out=sys.argv[2] + "/wide", progress=False, plot=False,
                          width=2)
    for other in (two, wide):
        np.testing.assert_allclose(other.elevation, one.elevation, rtol=0, atol=1e-12)
        np.testing.assert_allclose(other.pressure, one.pressure, rtol=1e-10, atol=1e-8)
    print("max elevation", np.max(np.abs(one.elevation)))
""")


def test_two_device_sharded_batch_equals_one_device_batch(tmp_path):
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    proc = subprocess.run([sys.executable, "-c", SHARDED, str(COUPLED), str(tmp_path)],
                          capture_output=True, text=True, timeout=900, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert float(proc.stdout.split()[-1]) > 1e-3


def _free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_two_process_sweep_equals_one_process(tmp_path):
    # Two processes on this machine stand in for two hosts: jax.distributed over gloo, one
    # CPU device each; the case axis spans both and process 0 writes the file.
    script = Path(sys.executable).parent / "jaxslosh"
    cmd = [str(script)] if script.is_file() else [sys.executable, "-m", "jaxslosh"]
    port = _free_port()
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=1")
    sets = ["--set", "numerics.dx=0.08", "--set", "run.duration=0.1",
            "--set", 'numerics.dtype="float64"']
    procs = [subprocess.Popen([*cmd, "sweep", str(COUPLED), *sets, "--out", str(tmp_path / "mp"),
                               "--quiet", "--no-plot", "--distributed",
                               "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2",
                               "--process-id", str(i)], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for i in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs[0][1][-2000:] + outs[1][1][-2000:]
    assert "wrote" in outs[0][0] and "wrote" not in outs[1][0]   # process 0 writes
    scene = jaxslosh.load_scene(COUPLED, {"numerics.dx": 0.08, "run.duration": 0.1,
                                          "numerics.dtype": "float64"})
    import jax

    alone = jaxslosh.sweep(scene, out=tmp_path / "one", progress=False, plot=False,
                           devices=jax.devices()[:1])
    both = jaxslosh.load_results(tmp_path / "mp")
    assert list(both.cases["status"]) == ["completed"] * 5
    np.testing.assert_allclose(both.elevation, alone.elevation, rtol=0, atol=1e-12)


# ---------------------------------------------------------------- command line
def test_cli_sweep_and_check(tmp_path):
    script = Path(sys.executable).parent / "jaxslosh"
    cmd = [str(script)] if script.is_file() else [sys.executable, "-m", "jaxslosh"]
    sets = ["--set", "numerics.dx=0.08", "--set", "run.duration=0.1",
            "--set", "sweep.pitch.phase_deg=[0, 0, 0, 90, 270]"]
    proc = subprocess.run([*cmd, "check", str(COUPLED), *sets], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0 and "5 cases (zip) in 1 compiled group" in proc.stdout
    proc = subprocess.run([*cmd, "sweep", str(COUPLED), *sets, "--out", str(tmp_path),
                           "--quiet", "--no-plot"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    res = jaxslosh.load_results(tmp_path)
    assert list(res.cases["pitch.phase_deg"]) == [0, 0, 0, 90, 270]
    bad = subprocess.run([*cmd, "sweep", str(ROOT / "configs/faltinsen_T1.3.toml")],
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "no [sweep] table" in bad.stderr
    assert "Traceback" not in bad.stderr
