"""jaxslosh chart speed-accuracy: every point computed, written, and reused on a rerun."""

import csv
import subprocess
import sys

import numpy as np

from jaxslosh.studies.chart import speed_accuracy


def test_speed_accuracy_chart_writes_png_csv_and_reuses_runs(tmp_path):
    # Coarsest resolutions only (the README chart uses dx = 0.04 ... 0.01).
    png, csv_path, rows, order = speed_accuracy(tmp_path, dx=(0.05,), small_dx=(0.05, 0.04),
                                                progress=False)
    assert png.stat().st_size > 20_000
    with csv_path.open() as fh:
        table = list(csv.DictReader(fh))
    assert [r["model"] for r in table] == ["linear", "second_order", "sph", "sph", "sph"]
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
                           "--quiet"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert f"observed order of convergence (small amplitude): {order:.2f}" in proc.stdout
