"""SPHERIC Test 10: is sensor 1's post-impact plateau the hydrostatic pressure of the liquid
standing at the wall?

Issue 19 asks for each impact's plateau (the block-max pressure 0.1-0.2 s after it) within
15 % of the record's. The SPH plateaus after impacts 2-4 are 40-90 % high at every dx tried
(docs/validation.md). This script separates the two ways a plateau can be high:

- too much liquid at the wall (the wave carries more water up the wall than the
  experiment's), or
- a wall pressure above the hydrostatic pressure of the liquid that is there (the
  acoustic noise of weakly-compressible SPH lifting each 1 ms block's maximum, or a dynamic
  pressure of the run-up and run-down).

It runs configs/spheric_test10_lateral_water.toml at ``--dx`` with, added (they read the
flow and do not change it): probes at the left wall (x = dx / 2, dx, 2 dx) and a column of
wall sensors above sensor 1 (z = 0.093 ... 0.173 m, every 2 cm), read at every step. For each
impact of the run and of the record, over the window 0.1-0.2 s after it:

- ``plateau_max_pa`` / ``plateau_mean_pa``: the mean of sensor 1's block max / block mean
  (the record's two columns, and the run's every-step max and mean of each 1 ms interval);
- ``column_m``: the liquid standing above sensor 1, d + eta - z_s, from the wall probe
  (x = dx / 2; elevation along the tank's vertical);
- ``hydrostatic_pa``: rho0 g cos(theta) times that column (the Euler force of the roll,
  r theta'' at r = l / 2, is at most 5 % of g here and is left out: its sign alternates);
- ``gradient_pa_per_m``: -dp/dz at the wall from the wetted sensors of the column (block
  means; least squares), against rho0 g cos(theta) for a hydrostatic column;
- the record's plateau as a column of water, plateau / (rho0 g);
- ``event_impulse_pa_s`` (and the record's): the integral of sensor 1's block mean over
  the whole wetting event, 0.05 s before the impact to 0.6 s after (the wall is dry again
  0.45-0.55 s after each impact, in the record and the run): how much water the wave puts
  on the wall and for how long, a like-for-like figure that the 1 ms peaks' chaos does not
  touch; and ``profile_mbar`` (and the record's): the block mean in 50 ms bins after the
  impact.

And the run's energy budget from one impact to the next (0.3 s before each; J per m of
breadth, results.h5 energy/): the liquid's energy (kinetic, potential, compression) before
each impact, and per cycle the tank's work, the losses (artificial viscosity and drag,
density diffusion, spray rule, wall contacts) and the change of the liquid's energy. A flow
at a steady state loses per cycle what the tank gives it.

``--set KEY=VALUE`` (repeatable) changes the scene for a sensitivity run (its own folder).

    python benchmarks/spheric_plateaus.py [--dx 0.006] [--out runs/spheric_plateaus]
        [--reuse] [--set numerics.alpha=0.03] [--json docs/spheric_plateaus.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import jaxslosh
from jaxslosh.studies.impacts import impact_metrics

sys.path.insert(0, str(Path(__file__).parent))
from _report import report  # noqa: E402

ROOT = Path(__file__).parents[1]
CONFIG = ROOT / "configs" / "spheric_test10_lateral_water.toml"
RECORD = ROOT / "jaxslosh" / "data" / "spheric_test10_lateral_water_1kHz.txt"
THRESHOLD = 1500.0      # Pa: the scene's pressure_record.threshold
MIN_PLATEAU = 200.0     # Pa: the scene's pressure_record.min_plateau
WINDOW = (0.1, 0.2)     # s after the impact: the plateau window of jaxslosh.studies.impacts
EVENT = (-0.05, 0.6)    # s about the impact: the wetting event
BINS = np.arange(0.0, 0.6, 0.05)   # s after the impact: the profile's 50 ms bins
COLUMN_Z = (0.093, 0.113, 0.133, 0.153, 0.173)   # m: sensor 1 and the wall column above it
G = 9.81


def record():
    """(t, block mean, block max, theta in rad) of the record, Pa."""
    data = np.loadtxt(RECORD, skiprows=1)
    return data[:, 0], data[:, 1] * 100.0, data[:, 6] * 100.0, np.radians(data[:, 2])


def window_mean(t, series, start):
    w = (t >= start + WINDOW[0]) & (t < start + WINDOW[1])
    return float(np.nanmean(series[w], axis=0)) if series.ndim == 1 else np.nanmean(
        series[w], axis=0)


def event_impulse(t, p, start) -> float:
    w = (t >= start + EVENT[0]) & (t < start + EVENT[1])
    return float(np.trapezoid(p[w], t[w]))


def profile(t, p, start) -> list[float]:
    return [round(float(np.mean(p[(t >= start + b) & (t < start + b + 0.05)])) / 100, 2)
            for b in BINS]


def run_case(dx: float, out: Path, reuse: bool, sets: list[str]):
    overrides = {"numerics.dx": dx, "probes.x": [0.5 * dx, dx, 2 * dx, 0.05, 0.45, 0.85],
                 "sensors.positions": [[0.0, z] for z in COLUMN_Z]}
    for item in sets:
        key, _, value = item.partition("=")
        try:
            overrides[key] = json.loads(value)      # numbers, lists, true / false
        except json.JSONDecodeError:
            overrides[key] = value                  # a bare string, e.g. fourtakas
    scene = jaxslosh.load_scene(CONFIG, overrides)
    run_dir = out / ("_".join([f"dx{dx:g}", *(s.replace("=", "") for s in sets)]))
    if not (reuse and (run_dir / "results.h5").is_file()):
        t0 = time.perf_counter()
        jaxslosh.run(scene, out=run_dir, progress=True, plot=False)
        print(f"dx = {dx:g}: {time.perf_counter() - t0:.0f} s")
    return scene, jaxslosh.load_results(run_dir)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dx", type=float, default=0.006)
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "spheric_plateaus")
    ap.add_argument("--reuse", action="store_true", help="reuse a finished run in --out")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a scene change for a sensitivity run (repeatable)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)

    scene, res = run_case(args.dx, args.out, args.reuse, args.set)
    rho0, depth = scene.fluid.density, scene.fluid.depth
    t_rec, mean_rec, max_rec, theta_rec = record()
    t = res.sensor_time
    p_max, p_mean = res.peak_pressure, res.mean_pressure          # (T, S) Pa
    theta = np.interp(t, t_rec, theta_rec)
    g_n = rho0 * G * np.cos(theta)                                 # Pa/m along the tank vertical
    eta_wall = np.interp(t, res.probe_time, res.elevation[:, 0])   # m, x = dx / 2
    column = depth + eta_wall - COLUMN_Z[0]
    hydro = g_n * np.clip(column, 0.0, None)

    # -dp/dz at the wall from the wetted sensors of the column, each output time (block means)
    z = np.asarray(COLUMN_Z)
    wet = p_mean > MIN_PLATEAU
    gradient = np.full(t.shape, np.nan)
    for k in np.flatnonzero(wet[:, :2].all(axis=1)):
        zz, pp = z[wet[k]], p_mean[k, wet[k]]
        gradient[k] = -np.polyfit(zz, pp, 1)[0]

    sim_impacts = impact_metrics(t, p_max[:, 0], THRESHOLD, min_plateau=MIN_PLATEAU)
    rec_impacts = impact_metrics(t_rec, max_rec, THRESHOLD, min_plateau=MIN_PLATEAU)
    rows = []
    for k, rec in enumerate(rec_impacts):
        row = dict(impact=k + 1, record_arrival_s=rec.arrival,
                   record_plateau_max_pa=window_mean(t_rec, max_rec, rec.arrival),
                   record_plateau_mean_pa=window_mean(t_rec, mean_rec, rec.arrival))
        row["record_column_m"] = row["record_plateau_mean_pa"] / (rho0 * G)
        row["record_event_impulse_pa_s"] = event_impulse(t_rec, mean_rec, rec.arrival)
        row["record_profile_mbar"] = profile(t_rec, mean_rec, rec.arrival)
        near = [s for s in sim_impacts if abs(s.arrival - rec.arrival) < 0.2]
        if near:
            s = near[0]
            a = s.arrival
            row.update(
                arrival_s=a, plateau_max_pa=window_mean(t, p_max[:, 0], a),
                plateau_mean_pa=window_mean(t, p_mean[:, 0], a),
                column_m=window_mean(t, column, a), hydrostatic_pa=window_mean(t, hydro, a),
                gradient_pa_per_m=window_mean(t, gradient, a),
                hydrostatic_gradient_pa_per_m=window_mean(t, g_n, a),
                column_sensor_means_pa=[float(v) for v in window_mean(t, p_mean, a)])
            row["plateau_over_record"] = row["plateau_max_pa"] / row["record_plateau_max_pa"]
            row["plateau_over_hydrostatic"] = row["plateau_mean_pa"] / row["hydrostatic_pa"]
            row["column_over_record"] = row["column_m"] / row["record_column_m"]
            row["event_impulse_pa_s"] = event_impulse(t, p_mean[:, 0], a)
            row["event_impulse_over_record"] = (row["event_impulse_pa_s"]
                                                / row["record_event_impulse_pa_s"])
            row["profile_mbar"] = profile(t, p_mean[:, 0], a)
        rows.append(row)

    # The energy budget from one impact to the next (0.3 s before each)
    e = res.energy
    energy = e["kinetic"] + e["potential"] + e["compression"]
    marks = [np.searchsorted(res.probe_time, r["arrival_s"] - 0.3) for r in rows
             if "arrival_s" in r]
    cycles = []
    for i, j in zip(marks[:-1], marks[1:], strict=False):
        change = {k: float(e[k][j] - e[k][i]) for k in ("tank_work", "dissipation",
                                                        "diffusion_work", "spray_work",
                                                        "contact_work")}
        losses = (change["dissipation"] - change["diffusion_work"] - change["spray_work"]
                  - change["contact_work"])
        cycles.append(dict(start_s=float(res.probe_time[i]), end_s=float(res.probe_time[j]),
                           tank_work=change["tank_work"], losses=losses,
                           dissipation=change["dissipation"],
                           diffusion=-change["diffusion_work"], spray=-change["spray_work"],
                           energy_change=float(energy[j] - energy[i])))
    energy_before = [float(energy[i] - energy[0]) for i in marks]

    # The slow swing before the first impact (0.5-1.5 s): the same ratio where the record and
    # the run agree within 3 % (docs/validation.md)
    swing = (t > 0.5) & (t < 1.5) & (hydro > MIN_PLATEAU)
    swing_ratio = float(np.mean(p_mean[swing, 0]) / np.mean(hydro[swing]))

    print(f"SPHERIC Test 10, dx = {args.dx:g}: sensor 1's plateau 0.1-0.2 s after each impact")
    print("impact  record max/mean (mbar) = column (cm) | SPH max/mean (mbar)  wall column (cm) "
          " hydrostatic (mbar)  -dp/dz / rho g")
    for r in rows:
        if "arrival_s" not in r:
            print(f"{r['impact']:>6}  {r['record_plateau_max_pa'] / 100:5.1f} / "
                  f"{r['record_plateau_mean_pa'] / 100:4.1f} = {100 * r['record_column_m']:4.1f}"
                  " | no SPH impact within 0.2 s")
            continue
        print(f"{r['impact']:>6}  {r['record_plateau_max_pa'] / 100:5.1f} / "
              f"{r['record_plateau_mean_pa'] / 100:4.1f} = {100 * r['record_column_m']:4.1f} | "
              f"{r['plateau_max_pa'] / 100:5.1f} / {r['plateau_mean_pa'] / 100:4.1f}"
              f"            {100 * r['column_m']:5.1f}            {r['hydrostatic_pa'] / 100:5.1f}"
              f"            {r['gradient_pa_per_m'] / r['hydrostatic_gradient_pa_per_m']:5.2f}")
    print("wetting event (0.05 s before to 0.6 s after), impulse of the block mean (Pa s), "
          "record / SPH: " + ", ".join(
              f"{r['record_event_impulse_pa_s']:.0f} / {r.get('event_impulse_pa_s', np.nan):.0f}"
              for r in rows))
    print("liquid's energy 0.3 s before each impact (J/m, from t = 0): "
          + ", ".join(f"{v:.1f}" for v in energy_before))
    for c in cycles:
        print(f"  {c['start_s']:.2f}-{c['end_s']:.2f} s: tank work {c['tank_work']:.1f}, losses "
              f"{c['losses']:.1f} (viscosity and drag {c['dissipation']:.1f}, diffusion "
              f"{c['diffusion']:.1f}, spray {c['spray']:.1f}), energy change "
              f"{c['energy_change']:.1f} J/m")
    print(f"slow swing 0.5-1.5 s: sensor 1 block mean / hydrostatic of the wall column = "
          f"{swing_ratio:.3f}")
    report([dict(benchmark="spheric_plateaus", dx=args.dx, sets=args.set, impacts=rows,
                 swing_pressure_over_hydrostatic=swing_ratio,
                 energy_before_impacts_j_per_m=energy_before, cycles=cycles,
                 wall_time_s=float(res.attrs.get("wall_time_s", np.nan)),
                 max_density_error=float(res.attrs.get("max_density_error", np.nan)))],
           args.json)


if __name__ == "__main__":
    main()
