"""Ceiling-impact peaks and their noise in the paper's 50 s case, with and without density
diffusion (issue 19's last goal).

Runs (or reuses, when a completed results.h5 of the same scene is there)
``configs/stress/ceiling_50s.toml`` with a dense row of ceiling sensors near each side wall
(x = 0.02 ... 0.30 m and 1.43 ... 1.71 m, every 2 cm = 2 dx), each read at every step
(``sensors.peak_every_step``), once per ``--diffusion`` form (default: "none", the previous
release's scheme, and "antuono", today's default).

Noise. One wave striking the ceiling loads a stretch of it a few centimetres to decimetres wide,
over which the true peak pressure varies smoothly; weakly-compressible SPH adds a noise that
differs from one sensor to the next. For each impact (an output interval in which some sensor of
a row reads above ``--threshold``, intervals closer than 0.2 s merged into one impact) and each
row, take every sensor's peak over the impact (its every-step maximum), then:

- the impact's peak: the largest of them (Pa) and where;
- the spread between neighbours: the RMS over the row's interior sensors of the peak's
  departure from the mean of its two neighbours, |p_k - (p_{k-1} + p_{k+1}) / 2|, divided by
  the mean peak over the sensors that read above the threshold (dimensionless). A smooth load
  (linear across three sensors 2 cm apart) gives 0; independent noise of relative size s gives
  about 1.22 s;
- the coefficient of variation of the peaks over the wetted sensors (std / mean).

Writes OUT/ceiling_noise.json (one row per run, with its impacts; where a run stopped on a
health check, one more row per run over the window every run reached) and
OUT/ceiling_noise.png.
A run of the same scene with a longer run.duration already in OUT/<form> that has got at
least ``--duration`` far, finished or not, is reused for its first ``--duration`` seconds
(the same steps).

    python benchmarks/ceiling_noise.py [--out runs/ceiling_noise] [--diffusion none antuono]
        [--dx 0.01] [--duration 50] [--json docs/ceiling_noise.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import h5py
import numpy as np

import jaxslosh
from jaxslosh.output.results import load_if_complete
from jaxslosh.scene import scene_from_toml, scene_to_toml

CONFIGS = Path(__file__).parents[1] / "configs"
CEILING_Z = 1.05                                               # m, configs/stress/ceiling_50s
LEFT_ROW = np.round(np.arange(0.02, 0.301, 0.02), 4)           # m
RIGHT_ROW = np.round(1.73 - LEFT_ROW[::-1], 4)                 # m, mirror image
WALL_SENSORS = [[0.0, 0.9], [0.0, 0.3]]


def sensor_positions() -> list[list[float]]:
    """The two ceiling rows, then the configuration's two side-wall sensors."""
    return ([[float(x), CEILING_Z] for x in LEFT_ROW] + [[float(x), CEILING_Z] for x in RIGHT_ROW]
            + WALL_SENSORS)


def _longer_run(out: Path, scene) -> Path | None:
    """``out``'s results.h5 if it holds a run of ``scene``, or of it save for a longer
    run.duration (its first ``scene.run.duration`` seconds are then this run's, step for
    step), that has got at least that far, finished or not, or that stopped on a health check
    before (a run that stops again at the same step need not be repeated); else None."""
    path = out / "results.h5"
    try:
        with h5py.File(path, "r", locking=False) as f:
            text = f.attrs.get("config_toml")
            stopped = str(f.attrs.get("status", "")).startswith("failed")
            reached = float(f["sensors/time"][-1]) if f["sensors/time"].size else 0.0
    except (OSError, KeyError):
        return None
    if not text:
        return None
    other = scene_from_toml(text)
    same = dataclasses.replace(other, run=dataclasses.replace(other.run,
                                                              duration=scene.run.duration))
    if scene_to_toml(same) != scene_to_toml(scene):
        return None
    return path if stopped or reached >= scene.run.duration - 1e-9 else None


def _run(out: Path, overrides: dict) -> Path:
    """The results.h5 of the 50 s case with ``overrides``: reused when ``out`` holds it (or a
    longer run of it that has got this far, or one that stopped), else run. A run that stops
    on a health check (jaxslosh.SimulationError) keeps what it wrote; it is analysed as far
    as it got, and its stop is part of the report."""
    scene = jaxslosh.load_scene(CONFIGS / "stress" / "ceiling_50s.toml", overrides)
    done = load_if_complete(out, scene)
    if done is not None:
        print(f"{out}: reusing", flush=True)
        return done.path
    longer = _longer_run(out, scene)
    if longer is not None:
        print(f"{out}: reusing a run of this scene that got this far or stopped", flush=True)
        return longer
    t0 = time.perf_counter()
    try:
        jaxslosh.run(scene, out=out, progress=False, plot=False)
    except jaxslosh.SimulationError as stop:
        print(f"{out}: stopped: {stop}", flush=True)
    print(f"{out}: {time.perf_counter() - t0:.0f} s", flush=True)
    return out / "results.h5"


def impacts(peak: np.ndarray, t: np.ndarray, threshold: float, merge: float = 0.2):
    """Impacts of one sensor row: a list of (first, last) output-interval indices, each a run of
    intervals in which some sensor of the row (``peak`` (T, S), Pa) reads above ``threshold``,
    runs less than ``merge`` seconds apart joined into one."""
    hot = np.flatnonzero(peak.max(axis=1) > threshold)
    found: list[list[int]] = []
    for k in hot:
        if found and t[k] - t[found[-1][1]] < merge:
            found[-1][1] = int(k)
        else:
            found.append([int(k), int(k)])
    return [tuple(f) for f in found]


def neighbour_spread(peaks: np.ndarray, threshold: float) -> tuple[float, float, float]:
    """(spread between neighbours, coefficient of variation, the spread in Pa) of one impact's
    peaks along a row of equally spaced sensors (``peaks`` (S,), Pa), the first two relative
    to the mean peak of the sensors above ``threshold`` (see the module doc). NaN where fewer
    than 3 are above."""
    wet = peaks > threshold
    nan = float("nan")
    if wet.sum() < 3:
        return nan, nan, nan
    mean = peaks[wet].mean()
    inner = np.flatnonzero(wet[1:-1] & wet[:-2] & wet[2:]) + 1      # wet with both neighbours
    if inner.size == 0:
        return nan, float(peaks[wet].std() / mean), nan
    departure = peaks[inner] - 0.5 * (peaks[inner - 1] + peaks[inner + 1])
    rms = float(np.sqrt(np.mean(departure**2)))
    return rms / mean, float(peaks[wet].std() / mean), rms


def analyse(path: Path, threshold: float, until: float) -> dict:
    """The report row of one run over its first ``until`` seconds."""
    with h5py.File(path, "r", locking=False) as f:
        t = f["sensors/time"][()]
        keep = t <= until + 1e-9
        t = t[keep]
        peak = f["sensors/peak_pressure"][()][keep]
        position = f["sensors/position"][()]
        health = {k: f["health"][k][()][keep] for k in ("max_density_error", "particles_lost")}
        attrs = dict(f.attrs)
    rows = {"left": np.flatnonzero(np.isclose(position[:, 1], CEILING_Z) & (position[:, 0] < 0.5)),
            "right": np.flatnonzero(np.isclose(position[:, 1], CEILING_Z) & (position[:, 0] > 1.2))}
    found = []
    for side, cols in rows.items():
        x = position[cols, 0]
        for first, last in impacts(peak[:, cols], t, threshold):
            p = peak[first:last + 1][:, cols].max(axis=0)
            spread, cv, spread_pa = neighbour_spread(p, threshold)
            k = int(np.argmax(p))
            found.append(dict(side=side, time_s=float(t[first + int(np.argmax(
                peak[first:last + 1][:, cols].max(axis=1)))]), peak_pa=float(p[k]),
                peak_x_m=float(x[k]), wet_sensors=int((p > threshold).sum()),
                neighbour_spread=spread, neighbour_spread_pa=spread_pa, cv=cv,
                peaks_pa=p.round(1).tolist()))
    found.sort(key=lambda r: r["time_s"])
    spreads = np.array([r["neighbour_spread"] for r in found], float)
    cvs = np.array([r["cv"] for r in found], float)
    big = np.array([r["peak_pa"] for r in found], float)
    ok = np.isfinite(spreads)
    return dict(
        simulated_s=float(t[-1]), run_status=str(attrs.get("status", "")),
        max_density_error=float(health["max_density_error"].max()),
        max_particles_lost=int(health["particles_lost"].max()), threshold_pa=threshold,
        impacts=len(found), impacts_with_3_wet=int(ok.sum()),
        largest_peak_pa=float(big.max()) if big.size else 0.0,
        median_peak_pa=float(np.median(big)) if big.size else 0.0,
        median_neighbour_spread=float(np.median(spreads[ok])) if ok.any() else float("nan"),
        median_cv=float(np.median(cvs[ok])) if ok.any() else float("nan"),
        median_neighbour_spread_pa=float(np.median(
            [r["neighbour_spread_pa"] for r in found if np.isfinite(r["neighbour_spread_pa"])]
            or [float("nan")])),
        impact_list=found)


def _plot(png: Path, rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4))
    for r in (r for r in rows if r["window"] == "run"):
        imp = [i for i in r["impact_list"] if np.isfinite(i["neighbour_spread"])]
        label = r["density_diffusion"] + ("" if r["run_status"] == "completed" else
                                          f" (to {r['simulated_s']:.1f} s)")
        ax.plot([i["time_s"] for i in r["impact_list"]],
                [i["peak_pa"] / 1e3 for i in r["impact_list"]], "o", ms=3, label=label)
        bx.plot([i["peak_pa"] / 1e3 for i in imp], [i["neighbour_spread"] for i in imp], "o",
                ms=3, label=label)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("impact peak on the ceiling (kPa)")
    bx.set_xlabel("impact peak (kPa)")
    bx.set_ylabel("spread between neighbouring sensors (-)")
    for a in (ax, bx):
        a.legend(title="density diffusion", fontsize=8)
    fig.suptitle("Cui & Liu (2008) 50 s ceiling case, dx = 0.01: ceiling-impact peaks and noise")
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/ceiling_noise")
    p.add_argument("--diffusion", nargs="+", default=["none", "antuono"],
                   choices=("none", "molteni", "fourtakas", "antuono"))
    p.add_argument("--dx", type=float, default=0.01)
    p.add_argument("--duration", type=float, default=50.0)
    p.add_argument("--threshold", type=float, default=2000.0,
                   help="Pa: a sensor above this is loaded by an impact (default 2 kPa, "
                        "about 3 %% of the hydrostatic pressure at the bottom)")
    p.add_argument("--partial-wetting", action="store_true",
                   help="sensors.partial_wetting: a sensor only partly wet reads the wetted "
                        "share (a lone droplet no longer reads as a wet ceiling); runs in "
                        "OUT/<form>_partial_wetting")
    p.add_argument("--json", default=None, help="also write the report here")
    args = p.parse_args()
    out = Path(args.out)
    paths = {}
    for form in args.diffusion:
        over = {"numerics.dx": args.dx, "run.duration": args.duration,
                "numerics.density_diffusion": form, "sensors.positions": sensor_positions(),
                "sensors.peak_every_step": True, "sensors.partial_wetting": args.partial_wetting}
        paths[form] = _run(out / (form + ("_partial_wetting" if args.partial_wetting else "")),
                           over)
    rows = [dict(density_diffusion=form, window="run",
                 **analyse(path, args.threshold, args.duration))
            for form, path in paths.items()]
    # Where a run stopped early, the others again over the window all of them reached: the
    # same impacts side by side.
    common = min(r["simulated_s"] for r in rows)
    if common < args.duration - 1e-9:
        rows += [dict(density_diffusion=form, window="common",
                      **analyse(path, args.threshold, common))
                 for form, path in paths.items()]
    for row in rows:
        print(json.dumps({k: v for k, v in row.items() if k != "impact_list"}), flush=True)
    text = json.dumps(rows, indent=1)
    (out / "ceiling_noise.json").write_text(text)
    if args.json:
        Path(args.json).write_text(text)
    _plot(out / "ceiling_noise.png", rows)
    print(f"wrote {out / 'ceiling_noise.json'} and {out / 'ceiling_noise.png'}")


if __name__ == "__main__":
    main()
