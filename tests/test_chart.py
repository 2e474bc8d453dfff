"""jaxslosh chart speed-accuracy: every point computed, written, and reused on a rerun."""

import csv
import subprocess
import sys

import numpy as np

from jaxslosh.studies.chart import speed_accuracy
from jaxslosh.studies.impacts import compare_with_record


def test_speed_accuracy_chart_writes_png_csv_and_reuses_runs(tmp_path):
    # Coarsest resolutions only (the README chart uses dx = 0.04 ... 0.01); panel (d) on
    # SPHERIC Test 10 at dx = 0.02 over its first 2.6 s (one impact, at 2.374 s in the record).
    png, csv_path, rows, order = speed_accuracy(tmp_path, dx=(0.05,), small_dx=(0.05, 0.04),
                                                progress=False, impact_dx=(0.02,),
                                                impact_overrides={"run.duration": 2.6})
    assert png.stat().st_size > 20_000
    with csv_path.open() as fh:
        table = list(csv.DictReader(fh))
    assert [r["model"] for r in table] == ["linear", "second_order", "sph", "sph", "sph", "sph"]
    # Panel (d): the block-mean RMS against the record and the peak's distance from the
    # 100-run band in band sd, as jaxslosh.studies.impacts.compare_with_record gives them.
    (row,) = [r for r in rows if r["panel"] == "spheric_test10"]
    (impact,) = compare_with_record(tmp_path / "runs" / "test10_dx0.02").rows
    peak = impact["peak_pa"] if np.isfinite(impact["peak_pa"]) else 0.0
    assert np.isclose(row["peak_error_sd"], abs(peak - 3710.0) / 730.0)
    assert np.isclose(row["block_mean_rms_pa"],
                      compare_with_record(tmp_path / "runs" / "test10_dx0.02").block_mean_rms)
    # The slow 3.6 mbar swing before the impact: an error of the record's size, not of an
    # empty or exploded run.
    assert 20.0 < row["block_mean_rms_pa"] < 2000.0
    falt = [r for r in table if r["panel"] == "faltinsen"]
    for r in falt:
        assert 0.0 < float(r["rms_m"]) < 0.05 and 0.8 < float(r["correlation"]) <= 1.0
        assert float(r["wall_time_s"]) > 0
    errors = [float(r["error_vs_linear"]) for r in table if r["panel"] == "small_amplitude"]
    # The observed order is the slope of log(error) against log(dx) through the two points.
    assert np.isclose(order, np.log(errors[0] / errors[1]) / np.log(0.05 / 0.04))
    # Rerun through the CLI: every run is reused (same resolved scene), so it is quick and
    # prints the same table.
    proc = subprocess.run([sys.executable, "-m", "jaxslosh", "chart", "speed-accuracy",
                           "--out", str(tmp_path), "--dx", "0.05", "--small-dx", "0.05", "0.04",
                           "--impact-dx", "--quiet"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert f"observed order of convergence (small amplitude): {order:.2f}" in proc.stdout

