"""Reference records: loading the shipped Faltinsen record, malformed files, metrics."""

import numpy as np
import pytest

from jaxslosh.output.records import RecordError, compare, load_record, resolve_record


def test_shipped_record_is_sorted_and_deduplicated():
    t, eta = load_record(resolve_record("faltinsen2000_fig7_T1.3_probe.csv"))
    assert np.all(np.diff(t) > 0)
    assert 160 <= len(t) <= 171 and t[0] > 0 and t[-1] < 10.0
    assert 0.05 < eta.max() < 0.15 and -0.12 < eta.min() < -0.03  # a sloshing record in metres


@pytest.mark.parametrize("text,match", [
    ("t,eta\n0.1,0.2\n0.2,abc\n", ":3: not a row of numbers"),
    ("t,eta\n0.1,0.2,0.3\n0.2,0.1\n", ":2: 3 columns, expected 2"),
    ("t,eta\n0.1,0.2\n", "at least 2 data rows"),
    ("t,eta\n0.1,nan\n0.2,0.1\n", "finite"),
])
def test_malformed_record_names_the_line(tmp_path, text, match):
    p = tmp_path / "rec.csv"
    p.write_text(text)
    with pytest.raises(RecordError, match=match):
        load_record(p)


def test_missing_record():
    with pytest.raises(RecordError, match="not found"):
        resolve_record("no_such_record.csv")


def test_metrics_on_known_series():
    t = np.linspace(0, 10, 1001)
    model = 0.05 * np.sin(2 * t)
    t_rec = np.linspace(0.05, 9.95, 200)
    m = compare(t, model, t_rec, 0.05 * np.sin(2 * t_rec) + 0.01)
    assert m["rms"] == pytest.approx(0.01, rel=1e-3)      # constant offset: RMS = offset
    assert m["correlation"] == pytest.approx(1.0, abs=1e-6)
    window = compare(t, model, t_rec, 0.05 * np.sin(2 * t_rec), t_start=5.0)
    assert window["t_start"] >= 5.0


def test_shipped_spheric_pressure_record_in_pascal():
    """The SPHERIC Test 10 file as configs/spheric_test10_lateral_water.toml reads it: 8,350
    rows at 1 kHz, block max >= block mean in every block, converted from mbar (the data
    README's first impact: 36.8 mbar = 3680 Pa block max at 2.374 s)."""
    from jaxslosh.output.records import load_pressure_record

    rec = load_pressure_record(resolve_record("spheric_test10_lateral_water_1kHz.txt"),
                               ("t", "mean", "", "", "", "", "max"), "mbar")
    assert rec.time.shape == (8350,) and np.allclose(np.diff(rec.time), 1e-3)
    assert np.all(rec.block_max >= rec.block_mean - 1e-9)
    first = (rec.time > 2.2) & (rec.time < 2.6)
    k = np.argmax(rec.block_max[first])
    assert rec.time[first][k] == pytest.approx(2.374)
    assert rec.block_max[first][k] == pytest.approx(3683.4, abs=0.1)


def test_malformed_pressure_record_names_the_line_and_the_key(tmp_path):
    """Times that go back name the line; through a scene, check_record names
    pressure_record.file (before any compute)."""
    from helpers import make_scene
    from jaxslosh.output.records import check_record, load_pressure_record

    p = tmp_path / "p.txt"
    p.write_text("t max\n0.0 1\n0.001 2\n0.0005 3\n")
    with pytest.raises(RecordError, match=r"p.txt:4: times must increase"):
        load_pressure_record(p, ("t", "max"), "kPa")
    scene = make_scene(sensors={"positions": [[0.0, 0.1]]},
                       pressure_record={"file": str(p), "threshold": 1000.0})
    with pytest.raises(RecordError, match=r"^pressure_record.file: .*times must increase"):
        check_record(scene)
    p.write_text("t max\n0.0 1\n0.001 2\n")
    assert load_pressure_record(p, ("t", "max"), "kPa").block_max.tolist() == [1000.0, 2000.0]
