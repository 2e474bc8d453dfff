"""The analysis of benchmarks/convergence.py (frequency bands, the surface's modes, windowed
lag and amplitude) on synthetic series with known answers: the figures of docs/models.md's
mode-by-mode study rest on them."""

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
from convergence import band_rms, mode_fit, mode_projection, window_fit  # noqa: E402

OMEGA1 = 3.767
T = np.arange(0, 6.0, 0.01)


def test_band_rms_puts_each_sinusoid_in_its_band_and_adds_up():
    # 2 and 7 whole periods in the 6 s (0.556 and 1.946 omega_1): on FFT bins, so exact; a
    # frequency between bins leaks into its neighbours (0.7 omega_1 over 6 s: 18 % of the power).
    a, b = 2e-3, 1e-3
    w_a, w_b = 2 * math.pi * 2 / 6.0, 2 * math.pi * 7 / 6.0
    series = 0.5e-3 + a * np.cos(w_a * T) + b * np.sin(w_b * T)
    bands = band_rms(T, series, OMEGA1, norm=0.5)
    assert math.isclose(bands["0.5-0.85"], a / math.sqrt(2) / 0.5, rel_tol=1e-9)
    assert math.isclose(bands["1.3-2.5"], b / math.sqrt(2) / 0.5, rel_tol=1e-9)
    assert max(bands["0-0.5"], bands["0.85-1.3"], bands["2.5-5"], bands["5-inf"]) < 1e-12
    assert math.isclose(sum(v**2 for v in bands.values()), np.var(series) / 0.25,
                        rel_tol=1e-9)


def test_mode_projection_recovers_the_cosine_amplitudes():
    length, n = 1.73, 58
    x = length * (np.arange(n) + 0.5) / n
    amp = {1: 3e-3, 2: -0.4e-3, 3: 0.2e-3, 5: 0.07e-3}
    eta = sum(a * np.cos(k * math.pi * x / length) for k, a in amp.items())
    eta = np.stack([eta, 2 * eta])                    # two times
    got = mode_projection(x, eta, length, modes=(1, 2, 3, 5))
    for k, a in amp.items():
        np.testing.assert_allclose(got[k], [a, 2 * a], rtol=1e-12, atol=1e-15)


def test_window_fit_and_mode_fit_recover_a_known_lag_and_amplitude():
    omega = 0.7 * OMEGA1
    ref = np.cos(omega * T) - np.cos(OMEGA1 * T)      # the forced mode 1 from rest
    late = 1.03 * (np.cos(omega * (T - 0.01)) - np.cos(OMEGA1 * (T - 0.01)))
    for w in window_fit(T, late, ref, windows=((1, 2), (3, 4))):
        assert math.isclose(w["lag_s"], 0.01, abs_tol=1e-9)
        assert math.isclose(w["amplitude"], 1.03, abs_tol=1e-9)
    fit = mode_fit(T, 1e-3 * ref, omega, OMEGA1)
    assert math.isclose(fit["forced_mm"], 1.0, rel_tol=1e-6)
    assert math.isclose(fit["free_mm"], 1.0, rel_tol=1e-6)
    assert abs(fit["free_omega_error"]) < 1e-6 and abs(fit["free_xi"]) < 1e-6
