"""ParaView (XDMF) export and animations (issue 7)."""

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest

import jaxslosh
from jaxslosh.output.animate import animate

CONFIG = Path(__file__).parents[1] / "configs" / "faltinsen_T1.3.toml"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    # dx = 0.06 (~290 fluid particles), 0.5 s with a snapshot every 0.1 s: 6 snapshots.
    out = tmp_path_factory.mktemp("export")
    jaxslosh.run(jaxslosh.load_scene(CONFIG, {"numerics.dx": 0.06, "run.duration": 0.5,
                                              "run.snapshot_interval": 0.1}),
                 out=out, progress=False, plot=False)
    return out


def _items(path):
    root = ET.parse(path).getroot()       # valid XML, or this raises
    assert root.tag == "Xdmf" and root.get("Version") == "3.0"
    return root, root.findall(".//DataItem")


def test_xdmf_names_existing_datasets_with_their_shapes(run_dir):
    root, items = _items(run_dir / "results.xdmf")
    grids = root.findall("./Domain/Grid/Grid")
    res = jaxslosh.load_results(run_dir)
    assert len(grids) == len(res.snapshot_times) == 6
    times = [float(g.find("Time").get("Value")) for g in grids]
    np.testing.assert_allclose(times, res.snapshot_times)
    with h5py.File(run_dir / "results.h5", "r") as f:
        for item in items:
            file, path = item.text.split(":")
            assert file == "results.h5" and path in f, path
            shape = tuple(int(d) for d in item.get("Dimensions").split())
            assert f[path].shape == shape, path
            assert int(item.get("Precision")) == f[path].dtype.itemsize
        n = res.attrs["n_fluid"]
        for g in grids:
            assert g.find("Topology").get("NumberOfElements") == str(n)
            names = {a.get("Name") for a in g.findall("Attribute")}
            assert names == {"velocity", "density", "pressure"}


def test_meshio_reads_the_time_series_back(run_dir):
    meshio = pytest.importorskip("meshio")
    res = jaxslosh.load_results(run_dir)
    snaps = [res.snapshot(k) for k in range(len(res.snapshot_times))]
    with meshio.xdmf.TimeSeriesReader(run_dir / "results.xdmf") as reader:
        points, cells = reader.read_points_cells()
        np.testing.assert_allclose(points, snaps[0]["position"])
        assert cells[0].type == "vertex" and len(cells[0].data) == res.attrs["n_fluid"]
        assert reader.num_steps == 6
        for k in range(reader.num_steps):
            t, point_data, _ = reader.read_data(k)
            snap = snaps[k]
            assert t == pytest.approx(snap["time"])
            np.testing.assert_allclose(point_data["pressure"], snap["pressure"])
            np.testing.assert_allclose(point_data["velocity"], snap["velocity"])


def test_xdmf_is_rewritten_atomically_with_the_run(run_dir, tmp_path):
    from jaxslosh.output.xdmf import write_xdmf

    again = write_xdmf(run_dir, out=tmp_path / "copy.xdmf")
    assert again.read_text() == (run_dir / "results.xdmf").read_text()
    assert not list(run_dir.glob("*.tmp"))


@pytest.mark.parametrize("color", ["pressure", "speed"])
def test_animate_writes_one_frame_per_snapshot(run_dir, tmp_path, color):
    from PIL import Image

    path = animate(run_dir, out=tmp_path / f"{color}.gif", color=color)
    assert path.stat().st_size > 10_000
    with Image.open(path) as im:
        assert im.n_frames == 6


def test_animate_explains_what_is_missing(tmp_path):
    # A modal run has no particles: no snapshots to animate.
    jaxslosh.run(jaxslosh.load_scene(CONFIG, {"model": "linear", "run.duration": 0.5}),
                 out=tmp_path, progress=False, plot=False)
    with pytest.raises(ValueError, match=r"0 snapshot\(s\).*run.snapshot_interval"):
        animate(tmp_path)
    with pytest.raises(ValueError, match="color: must be one of pressure | speed"):
        animate(tmp_path, color="vorticity")


def test_cli_animate(run_dir, tmp_path):
    script = Path(sys.executable).parent / "jaxslosh"
    cmd = [str(script)] if script.is_file() else [sys.executable, "-m", "jaxslosh"]
    proc = subprocess.run([*cmd, "animate", str(run_dir), "--out", str(tmp_path / "a.gif"),
                           "--fps", "5"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "a.gif").stat().st_size > 10_000
    bad = subprocess.run([*cmd, "animate", str(run_dir), "--out", str(tmp_path / "a.avi")],
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and ".mp4 or a .gif" in bad.stderr
    assert "Traceback" not in bad.stderr
