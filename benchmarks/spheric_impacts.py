"""SPHERIC Benchmark Test 10 (lateral water impact, 18 % fill): SPH impact pressures against the
measured record and the 100-run scatter band.

Runs configs/spheric_test10_lateral_water.toml (the tank driven by its measured roll record)
over the whole record (8 s) with 1 ms outputs, so that sensor 1's every-step maximum and mean
of each output interval are the experiment's 1 ms block max and block mean, for each dx,
density-diffusion form, mach and tank breadth asked for (``--breadth none``: without the
front/back-wall boundary-layer damping of the scene's [damping] table, a purely 2D tank).
For the simulation and the record it reports, per impact (jaxslosh.studies.impacts,
threshold 15 mbar, an impact wets the wall: at least 2 mbar after it):
arrival time, block-max peak, time above half the peak, impulse, plateau 0.1-0.2 s after;
the pre-impact swing; the RMS of the block-mean difference over the whole record; the run's
wall time, max density error (liquid), spray particles and lost particles.
The 100-run band (Botia-Vera et al. 2010, jaxslosh/data/spheric_test10_README.md): peak means
37.1, 48.2, 46.9, 46.4 mbar, standard deviations 7.3, 15.0, 17.1, 13.2 mbar. Draws
docs/img/spheric_impacts.png (record, simulation, band) with ``--plot``.

    python benchmarks/spheric_impacts.py [--dx 0.006] [--diffusion antuono] [--mach 0.035]
        [--breadth scene|none|B] [--kernel gaussian_c1|gaussian] [--json FILE] [--out runs/spheric]
        [--plot docs/img/spheric_impacts.png] [--duration 8.0] [--reuse]
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from pathlib import Path

import numpy as np

import jaxslosh
from jaxslosh.scene import scene_to_toml
from jaxslosh.studies.impacts import impact_metrics, pre_impact_swing, series_rms

sys.path.insert(0, str(Path(__file__).parent))
from _report import report  # noqa: E402

ROOT = Path(__file__).parents[1]
CONFIG = ROOT / "configs" / "spheric_test10_lateral_water.toml"
RECORD = ROOT / "jaxslosh" / "data" / "spheric_test10_lateral_water_1kHz.txt"
BAND_MEAN = np.array([37.1, 48.2, 46.9, 46.4]) * 100.0     # Pa
BAND_SD = np.array([7.3, 15.0, 17.1, 13.2]) * 100.0
THRESHOLD = 1500.0                                          # Pa (15 mbar)
MIN_PLATEAU = 200.0     # Pa: an impact wets the wall (the scene's pressure_record.min_plateau)


def measured():
    """(t, block mean, block max) of sensor 1 in Pa."""
    data = np.loadtxt(RECORD, skiprows=1)
    return data[:, 0], data[:, 1] * 100.0, data[:, 6] * 100.0


def metrics(t, mean, peak) -> dict:
    impacts = impact_metrics(t, peak, THRESHOLD, min_plateau=MIN_PLATEAU)
    return dict(arrival_s=[i.arrival for i in impacts], peak_pa=[i.peak for i in impacts],
                above_half_ms=[1e3 * i.duration_above_half for i in impacts],
                impulse_pa_s=[i.impulse for i in impacts],
                plateau_pa=[i.plateau for i in impacts],
                swing_pa=pre_impact_swing(t, mean, THRESHOLD, min_plateau=MIN_PLATEAU))


def simulate(dx: float, diffusion: str, duration: float, out: Path, reuse: bool = False,
             mach: float | None = None, breadth: str = "scene", kernel: str = "gaussian_c1",
             wall_viscosity: float | None = None) -> tuple[dict, object]:
    over = {"numerics.dx": dx, "run.duration": duration, "run.output_interval": 0.001,
            "numerics.density_diffusion": diffusion, "numerics.kernel": kernel}
    if mach is not None:   # c0 = sqrt(g d) / mach, as this benchmark's earlier figures
        base = jaxslosh.load_scene(CONFIG)
        over["numerics.sound_speed"] = math.sqrt(base.fluid.gravity * base.fluid.depth) / mach
    if wall_viscosity is not None:
        over["numerics.wall_viscosity"] = wall_viscosity
    if breadth == "none":
        over["damping"] = None
    elif breadth != "scene":
        over["damping.breadth"] = float(breadth)
    scene = jaxslosh.load_scene(CONFIG, over)
    run_dir = out / (f"{diffusion}_{dx}" + ("" if mach is None else f"_mach{mach:g}")
                     + ("" if breadth == "scene" else f"_breadth_{breadth}")
                     + ("" if kernel == "gaussian_c1" else f"_kernel_{kernel}")
                     + ("" if wall_viscosity is None else f"_wallvisc{wall_viscosity:g}"))
    if reuse and (run_dir / "results.h5").is_file():
        res = jaxslosh.load_results(run_dir)
        if res.status == "completed" and res.attrs.get("config_toml") == \
                scene_to_toml(scene):
            row = _row(res, dx, diffusion, res.status, float(res.attrs["wall_time_s"]))
            return row, res
        print(f"{run_dir}: not a completed run of this scene, running it", file=sys.stderr)
    t0 = time.perf_counter()
    try:
        res = jaxslosh.run(scene, out=run_dir, progress=False, plot=False)
        status = res.status
    except jaxslosh.SimulationError as exc:
        res = jaxslosh.load_results(run_dir)
        status = f"failed: {exc}"
    return _row(res, dx, diffusion, status, time.perf_counter() - t0), res


def _row(res, dx: float, diffusion: str, status: str, wall: float) -> dict:
    t_rec, mean_rec, _ = measured()
    scene = jaxslosh.scene_from_toml(res.attrs["config_toml"])
    damping = scene.damping
    row = dict(case="simulation", dx=dx, density_diffusion=diffusion, status=status,
               kernel=scene.numerics.kernel, wall_viscosity=scene.numerics.wall_viscosity,
               breadth_m=None if damping is None else damping.breadth,
               sound_speed=float(res.attrs["sound_speed"]),
               wall_s=round(wall, 1), simulated_s=float(res.sensor_time[-1]),
               n_fluid=int(res.attrs.get("n_fluid", 0)),
               max_density_error=float(np.max(res.health["max_density_error"])),
               max_spray_particles=int(np.max(res.health.get("spray_particles", [0]))),
               particles_lost=int(np.max(res.health["particles_lost"])),
               block_mean_rms_pa=series_rms(res.sensor_time, res.mean_pressure[:, 0], t_rec,
                                            mean_rec),
               **metrics(res.sensor_time, res.mean_pressure[:, 0], res.peak_pressure[:, 0]))
    return row


def plot(runs, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, mean, peak = measured()
    fig, ax = plt.subplots(figsize=(11, 4.2))
    ax.plot(t, peak / 100, color="k", lw=1.0, zorder=5, label="record, 1 ms block max")
    for label, res in runs:
        ax.plot(res.sensor_time, res.peak_pressure[:, 0] / 100, lw=0.8,
                label=f"SPH {label}, 1 ms block max")
    arrivals = metrics(t, mean, peak)["arrival_s"]
    ax.errorbar(arrivals[:4], BAND_MEAN / 100, yerr=BAND_SD / 100, fmt="ks", capsize=4,
                label="100-run mean +- 1 sd")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("sensor 1 pressure (mbar)")
    ax.set_xlim(0, t[-1])
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title("SPHERIC Test 10, lateral water impact, sensor 1")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, nargs="+", default=[0.006])
    ap.add_argument("--diffusion", nargs="+", default=["antuono"],
                    choices=["none", "molteni", "fourtakas", "antuono"])
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--mach", type=float, nargs="+", default=[None],
                    help="sqrt(g d) / c0, setting numerics.sound_speed (default: the scene's "
                    "c0 = 27.3 m/s, mach 0.035)")
    ap.add_argument("--breadth", nargs="+", default=["scene"],
                    help="the tank breadth of the boundary-layer damping: 'scene' (the "
                    "scene's 0.062 m), 'none' (no [damping]: a 2D tank) or a value in m")
    ap.add_argument("--kernel", nargs="+", default=["gaussian_c1"],
                    choices=["gaussian_c1", "gaussian"],
                    help="numerics.kernel (gaussian: eq. (10) as printed, before 2026-12-20)")
    ap.add_argument("--wall-viscosity", type=float, nargs="+", default=[None],
                    help="numerics.wall_viscosity, the factor on the artificial viscosity "
                    "between fluid and wall particles (default: the scene's)")
    ap.add_argument("--out", default="runs/spheric")
    ap.add_argument("--json")
    ap.add_argument("--plot")
    ap.add_argument("--reuse", action="store_true",
                    help="reuse a completed run of the same scene in --out")
    args = ap.parse_args(argv)
    out = Path(args.out)
    runs = []

    def rows():
        t, mean, peak = measured()
        yield dict(case="record", **metrics(t, mean, peak),
                   band_mean_pa=BAND_MEAN.tolist(), band_sd_pa=BAND_SD.tolist())
        for diffusion, dx, mach, breadth, kernel, wall in itertools.product(
                args.diffusion, args.dx, args.mach, args.breadth, args.kernel,
                args.wall_viscosity):
            row, res = simulate(dx, diffusion, args.duration, out, args.reuse, mach, breadth,
                                kernel, wall)
            runs.append((f"dx {dx:g} {diffusion}" + ("" if mach is None else f" mach {mach:g}")
                         + ("" if breadth == "scene" else f" breadth {breadth}")
                         + ("" if kernel == "gaussian_c1" else f" {kernel}")
                         + ("" if wall is None else f" wall viscosity {wall:g}"), res))
            inside = [bool(abs(p - m) <= s) for p, m, s in
                      zip(row["peak_pa"], BAND_MEAN, BAND_SD, strict=False)]
            row["peaks_inside_band"] = inside
            yield row

    report(rows(), args.json)
    if args.plot and runs:
        plot(runs, Path(args.plot))
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
