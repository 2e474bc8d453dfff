"""Long validations (pytest -m slow): SPH against the digitized Faltinsen record."""

from pathlib import Path

import pytest

import jaxslosh
from jaxslosh.records import compare, load_record, resolve_record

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
