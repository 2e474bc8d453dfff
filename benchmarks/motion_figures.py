"""The figures and numbers of docs/motion.md, one per motion scene in configs/:

- docs/img/heave_growth.png: parametric sloshing (configs/heave_parametric.toml), mode-1
  amplitude in SPH at two resolutions and in linear modal theory against the Mathieu growth
  exp(eps omega1 t / 4);
- docs/img/roll_record.png: the SPHERIC Test 10 tank driven by its measured roll record
  (configs/spheric_test10_roll_record.toml): the angle, the sensor-1 pressure of SPH and of
  linear theory against the measurement, the wall elevations;
- docs/img/irregular_exceedance.png: the 16-seed irregular ensemble at dx = 0.04
  (configs/irregular_ensemble.toml) run as one batch, its crest exceedance (the plot of
  ``jaxslosh plot``);
- docs/motion_figures.json: the measured growth rates, wall times and statistics.

    python benchmarks/motion_figures.py [--out runs/motion] [--only heave|record|ensemble]

A finished run in --out is reused. Measured 2026-12-16 on the 2-core machine: about 6 min
(heave 84 s, record 41 s, ensemble 222 s, plus compilation).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.signal import find_peaks  # noqa: E402

import jaxslosh  # noqa: E402
from jaxslosh.modal import (  # noqa: E402
    output_times,
    sensor_pressure,
    solve_modal,
    wall_elevation,  # noqa: E402
)

ROOT = Path(__file__).resolve().parents[1]
IMG = ROOT / "docs" / "img"


def _run(scene, out: Path):
    if (out / "results.h5").is_file():
        res = jaxslosh.load_results(out)
        if res.status == "completed":
            return res, float(res.attrs.get("wall_time_s", float("nan")))
    t0 = time.perf_counter()
    res = jaxslosh.run(scene, out=out, plot=False, progress=False)
    return res, time.perf_counter() - t0


def _growth(t, eta, t0, t1):
    peaks, _ = find_peaks(np.abs(eta))
    keep = (t[peaks] >= t0) & (t[peaks] <= t1)
    return float(np.polyfit(t[peaks][keep], np.log(np.abs(eta[peaks][keep])), 1)[0])


def heave(out: Path) -> dict:
    scene = jaxslosh.load_scene(ROOT / "configs/heave_parametric.toml")
    w1 = scene.omega1
    eps = scene.heave.amplitude * scene.motion_frequency(scene.heave) ** 2 / scene.fluid.gravity
    theory = w1 * eps / 4
    fig, ax = plt.subplots(figsize=(8, 3.4))
    row = dict(omega1=w1, eps=eps, theory_rate=theory)
    t_end = 6.0     # before saturation (k1 a < 0.15)
    for dx in (0.025, 0.0125):
        res, wall = _run(scene.replace(**{"numerics.dx": dx}), out / f"heave_dx{dx:g}")
        mode1 = 0.5 * (res.elevation[:, 0] - res.elevation[:, 1])
        rate = _growth(res.probe_time, mode1, 1.0, t_end)
        row[f"sph_dx{dx:g}"] = dict(rate=rate, ratio=rate / theory, wall_s=wall,
                                    n_fluid=int(res.attrs["n_fluid"]))
        ax.semilogy(res.probe_time, np.abs(mode1), lw=0.8,
                    label=f"SPH dx = {dx:g} m: rate {rate / theory:.3f} x theory")
    modal = scene.replace(model="linear")
    t = output_times(modal)
    zeta = -np.asarray(solve_modal(modal, t).zeta[:, 0])
    rate = _growth(t, zeta, 1.0, t_end)
    row["modal"] = dict(rate=rate, ratio=rate / theory)
    ax.semilogy(t, np.abs(zeta), "k", lw=0.6, label=f"linear modal: {rate / theory:.3f} x theory")
    a0 = scene.initial.surface_amplitude
    ax.semilogy(t, a0 * np.exp(theory * t), "r--", lw=1,
                label=f"a0 exp(eps omega1 t / 4), eps = {eps:.2f}")
    ax.axvspan(1.0, t_end, color="0.93", zorder=0)
    ax.set(xlabel="time (s)", ylabel="|mode-1 elevation| (m)", ylim=(1e-4, 0.3),
           title="Heave at 2 omega1: Mathieu growth (fit window shaded)")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(IMG / "heave_growth.png", dpi=110)
    plt.close(fig)
    return row


def record(out: Path) -> dict:
    from jaxslosh.motion import load_motion_record

    scene = jaxslosh.load_scene(ROOT / "configs/spheric_test10_roll_record.toml")
    res, wall = _run(scene, out / "roll_record")
    modal = scene.replace(model="linear", **{"run.duration": 8.0})
    t = output_times(modal)
    sol = solve_modal(modal, t, rtol=1e-7, atol=1e-9)
    p_lin = np.asarray(sensor_pressure(modal, sol))[:, 0]
    walls = np.asarray(wall_elevation(modal, sol))
    rec = load_motion_record(scene)
    data = np.loadtxt(ROOT / "jaxslosh/data/spheric_test10_lateral_water_1kHz.txt", skiprows=1)
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    axes[0].plot(rec.time, np.degrees(rec.columns["theta"]), lw=0.8)
    axes[0].set(ylabel="roll theta (deg)", title="SPHERIC Test 10 tank driven by its measured "
                "roll record")
    axes[1].plot(data[:, 0], data[:, 1], color="0.5", lw=0.6, label="measured, 1 ms mean")
    axes[1].plot(res.sensor_time, res.pressure[:, 0] / 100, lw=0.8,
                 label=f"SPH dx = {scene.numerics.dx:g} m (sensor pressure, eq. 17)")
    axes[1].plot(t, p_lin / 100, "k--", lw=0.6, label="linear modal theory")
    axes[1].axvspan(scene.run.duration, 8.0, color="0.93", zorder=0)
    axes[1].set(ylabel="sensor 1 (mbar)", ylim=(-5, 60))
    axes[1].legend(fontsize=7)
    axes[2].plot(res.probe_time, res.elevation[:, 0], lw=0.8, label="SPH, x = 0.05 m")
    axes[2].plot(t, walls[:, 0], "k--", lw=0.6, label="linear, left wall")
    axes[2].set(xlabel="time (s)", ylabel="elevation (m)")
    axes[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(IMG / "roll_record.png", dpi=110)
    plt.close(fig)
    early = (t > 0.7) & (t < 1.3)
    second = (t > 1.5) & (t < 2.3)
    return dict(wall_s=wall, n_fluid=int(res.attrs["n_fluid"]),
                steps=int(round(scene.run.duration / float(res.attrs["dt"]))),
                swing_linear_mbar=float(np.max(p_lin[early]) / 100),
                swing_sph_mbar=float(np.max(res.pressure[(res.sensor_time > 0.7)
                                                         & (res.sensor_time < 1.3), 0]) / 100),
                swing_measured_mbar=float(np.max(data[(data[:, 0] > 0.7) & (data[:, 0] < 1.3),
                                                      1])),
                swing_time_linear_s=float(t[early][np.argmax(p_lin[early])]),
                swing_time_measured_s=float(data[(data[:, 0] > 0.7) & (data[:, 0] < 1.3), 0][
                    np.argmax(data[(data[:, 0] > 0.7) & (data[:, 0] < 1.3), 1])]),
                rms_before_impact_sph_mbar=float(np.sqrt(np.mean((np.interp(
                    data[data[:, 0] < 2.3, 0], res.sensor_time, res.pressure[:, 0] / 100)
                    - data[data[:, 0] < 2.3, 1]) ** 2))),
                rms_before_impact_linear_mbar=float(np.sqrt(np.mean((np.interp(
                    data[data[:, 0] < 2.3, 0], t, p_lin / 100) - data[data[:, 0] < 2.3, 1])
                    ** 2))),
                second_swing_linear_mbar=float(np.max(p_lin[second]) / 100))


def ensemble(out: Path) -> dict:
    from jaxslosh.studies.statistics import ensemble_statistics

    scene = jaxslosh.load_scene(ROOT / "configs/irregular_ensemble.toml")
    run_dir = out / "irregular_ensemble"
    if not (run_dir / "results.h5").is_file() or \
            jaxslosh.load_results(run_dir).status != "completed":
        jaxslosh.sweep(scene, out=run_dir, progress=False)
    from jaxslosh.output.plot import plot_exceedance

    stats = ensemble_statistics(run_dir)
    plot_exceedance(run_dir, out=IMG / "irregular_exceedance.png")
    res = jaxslosh.load_results(run_dir)
    return dict(cases=len(res.labels), groups=int(res.attrs.get("n_groups", 0)),
                wall_s=float(res.attrs["wall_time_s"]),
                crests=int(stats.crests[0].size), weibull_k=float(stats.weibull[0, 0]),
                weibull_scale_m=float(stats.weibull[0, 1]),
                largest_crest_m=float(np.nanmax(stats.max_crest)),
                sensor_peak_pa=float(np.nanmax(stats.sensor_peak)))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/motion")
    ap.add_argument("--only", choices=("heave", "record", "ensemble"), default=None)
    args = ap.parse_args(argv)
    out = Path(args.out)
    path = ROOT / "docs" / "motion_figures.json"
    numbers = json.loads(path.read_text()) if path.is_file() else {}
    for name, fn in (("heave", heave), ("record", record), ("ensemble", ensemble)):
        if args.only in (None, name):
            numbers[name] = fn(out)
            print(name, json.dumps(numbers[name]), flush=True)
    import jax

    numbers["measured"] = (f"{time.strftime('%Y-%m-%d')}, {os.cpu_count()} cores "
                           f"{platform.machine()}, jax {jax.__version__}")
    path.write_text(json.dumps(numbers, indent=1) + "\n")


if __name__ == "__main__":
    main()
