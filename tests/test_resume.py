"""Checkpoint and resume: a run killed with SIGKILL and resumed gives the same results as an
uninterrupted run, bit for bit, with nothing written before the kill lost or repeated.

Scene: the small test tank (dx = 0.025, 12 x 32 fluid particles) in float32, surged at
omega1 for 1 s with a checkpoint every 0.2 s: long enough that the kill lands in the middle of
the run, after neighbour-list rebuilds, with sloshing flow (so a state restored slightly wrong,
e.g. a rebuilt instead of a restored neighbour list, changes the float32 sums and shows).
"""

from __future__ import annotations

import subprocess
import sys

import h5py
import numpy as np
import pytest

from helpers import kill_after_checkpoint, make_scene
from jaxslosh.engine.checkpoint import load_checkpoint
from jaxslosh.output.results import load_results
from jaxslosh.scene import scene_to_toml

SERIES = ("probes/elevation", "sensors/pressure", "sensors/peak_pressure", "health/max_speed",
          "health/rebuilds", "energy/tank_work", "energy/kinetic")


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    scene = make_scene(numerics={"dtype": "float32"},
                       surge={"amplitude": 0.01, "frequency_ratio": 1.0},
                       sensors={"positions": [[0.0, 0.1], [0.8, 0.2]]},
                       run={"duration": 1.0, "checkpoint_interval": 0.2,
                            "snapshot_interval": 0.2})
    path = tmp_path_factory.mktemp("resume") / "scene.toml"
    path.write_text(scene_to_toml(scene))
    return path


def _cli(*args, wait=True):
    cmd = [sys.executable, "-m", "jaxslosh", "run", *args, "--quiet", "--no-plot"]
    if wait:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


@pytest.fixture(scope="module")
def reference(config, tmp_path_factory):
    out = tmp_path_factory.mktemp("uninterrupted")
    done = _cli(str(config), "--out", str(out))
    assert done.returncode == 0, done.stderr
    return out


def _read(path):
    with h5py.File(path, "r") as f:
        return {k: f[k][()] for k in SERIES + ("probes/time",)}, len(f["snapshots"])


def _kill_after_checkpoint(config, out, t_min):
    kill_after_checkpoint(_cli(str(config), "--out", str(out), wait=False), out, t_min, 240)


def test_sigkill_and_resume_equals_the_uninterrupted_run(config, reference, tmp_path):
    out = tmp_path / "killed"
    _kill_after_checkpoint(config, out, t_min=0.4)
    ckpt = load_checkpoint(out)
    assert 0.4 <= ckpt.time < 1.0
    before, _ = _read(out / "results.h5")
    n_kept = int(ckpt.attrs["n_rows"])
    assert len(before["probes/time"]) >= n_kept
    # A kill between appending rows to results.h5 and writing the checkpoint leaves rows
    # the checkpoint does not know of: add some, resuming must cut them back and recompute.
    with h5py.File(out / "results.h5", "r+") as f:
        for group in ("probes", "health"):
            for ds in f[group].values():
                if ds.maxshape[0] is None:
                    ds.resize(ds.shape[0] + 3, axis=0)
                    ds[-3:] = -1.0

    done = _cli("--resume", str(out))
    assert done.returncode == 0, done.stderr
    res = load_results(out)
    assert res.status == "completed"
    assert int(res.attrs["resumes"]) == 1
    final, n_snap = _read(out / "results.h5")
    ref, n_snap_ref = _read(reference / "results.h5")
    # nothing duplicated: one row per output time, strictly increasing
    assert np.array_equal(final["probes/time"], ref["probes/time"])
    assert np.all(np.diff(final["probes/time"]) > 0)
    assert n_snap == n_snap_ref == 6
    for key in SERIES:
        # the same series as the uninterrupted run, to the last bit
        assert np.array_equal(final[key], ref[key]), key
        # nothing written before the kill is lost or changed
        assert np.array_equal(final[key][:n_kept], before[key][:n_kept]), key
    last = res.snapshot(-1)
    with h5py.File(reference / "results.h5", "r") as f:
        assert np.array_equal(last["position"], f["snapshots/00005/position"][()])


def test_resume_refuses_what_it_cannot_do(config, reference, tmp_path, capsys):
    from jaxslosh import cli

    # a completed run is returned as it is
    assert cli.main(["run", "--resume", str(reference), "--quiet", "--no-plot"]) == 0
    assert "already completed" in capsys.readouterr().out
    # nothing to resume, or a scene given with it: one line naming what is wrong
    for argv, word in ((["--resume", str(tmp_path)], "checkpoint"),
                       ([str(config), "--resume", str(reference)], "give no CONFIG")):
        assert cli.main(["run", *argv, "--quiet"]) == 2
        err = capsys.readouterr().err.strip()
        assert word in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_checkpoint_is_replaced_atomically(tmp_path):
    """save_checkpoint never leaves a partial file under the final name: it writes a
    temporary file and renames it."""
    import jax.numpy as jnp

    from jaxslosh.engine.checkpoint import save_checkpoint
    from jaxslosh.sph.integrate import make_system

    sys_ = make_system(make_scene())
    state, nbrs = sys_.init()
    path = tmp_path / "checkpoint.h5"
    save_checkpoint(path, state, nbrs, {"time": np.zeros(1)}, time=0.0)
    first = path.stat().st_ino
    save_checkpoint(path, state, nbrs, {"time": np.zeros(2)}, time=0.1)
    assert path.stat().st_ino != first            # a new file renamed over the old one
    assert not (tmp_path / "checkpoint.h5.tmp").exists()
    ckpt = load_checkpoint(tmp_path)
    assert ckpt.time == 0.1 and ckpt.series["time"].shape == (2,)
    assert np.array_equal(ckpt.state["position"], np.asarray(state.position))
    assert jnp.asarray(ckpt.neighbors["[0]"]).shape == nbrs.idx.shape
