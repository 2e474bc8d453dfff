"""Long validations (pytest -m slow): SPH against the digitized Faltinsen record."""

from pathlib import Path

import pytest

import jaxslosh
from jaxslosh.output.records import compare, load_record, resolve_record

CONFIG = Path(__file__).parents[1] / "configs" / "faltinsen_T1.3.toml"


@pytest.mark.slow
def test_faltinsen_record_at_dx_002(tmp_path):
    # Linear modal theory scores RMS 0.024 m against this record (PHYSICS_NOTES s.4); the SPH
    # issue asks for no worse than 0.025 m at dx = 0.02 over 0-9.9 s. Measured: 0.0205 m.
    scene = jaxslosh.load_scene(CONFIG)
    res = jaxslosh.run(scene, out=tmp_path, progress=False, plot=False)
    t_r, e_r = load_record(resolve_record(scene.record.file, scene.source))
    m = compare(res.probe_time, res.elevation[:, 0], t_r, e_r, 0.0, 9.9)
    assert m["points"] > 150
    assert m["rms"] <= 0.025
    assert m["correlation"] >= 0.95


@pytest.mark.slow
def test_coupled_study_orders_the_phases_as_the_paper(tmp_path):
    # Cui & Liu (2008) s.4: with surge and pitch coupled, 0 deg gives the smallest and 180 deg
    # the largest elevation. About the bottom centre (the default) the pitch forcing g theta
    # opposes the surge forcing -xdd_s at 0 deg and adds to it at 180 deg, which is why.
    # Coarse (dx = 0.05, ~420 fluid particles) over the first envelope (20 s, peaks near 16 s).
    # Measured at dx = 0.03 over 0-20 s: 0.134 / 0.163 / 0.241 m for 0 / 90 / 180 deg.
    scene = jaxslosh.load_scene(Path(__file__).parents[1] / "configs/cuiliu_coupled.toml", {
        "numerics.dx": 0.05, "run.duration": 20.0})
    scene = scene.replace(sweep=None).replace(**{"sweep.pitch.phase_deg": [0.0, 90.0, 180.0]})
    res = jaxslosh.sweep(scene, out=tmp_path, progress=False, plot=False)
    peak = res.elevation[:, :, 0].max(axis=1)
    assert peak[0] < peak[1] < peak[2], peak
    assert peak[2] > 1.3 * peak[0], peak
