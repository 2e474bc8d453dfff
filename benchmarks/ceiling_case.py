"""The paper's 50 s ceiling case at dx = 0.01, and its Fig. 6 comparison with an open tank.

Runs (or reuses, when a completed results.h5 of the same scene is there)
``configs/stress/ceiling_50s.toml`` (closed tank, ceiling sensors read at every step, energy
budget, checkpoints) and ``configs/cuiliu_surge_0.9w1_open.toml`` (the same surge without a
ceiling, walls raised to 1.6 m), then reports:

- wall time, steps, neighbour rebuilds, max density error, max |v| / c0, particles lost
  (through a wall or out of the domain: the goal is 0) and across a wall line, for the
  closed tank;
- the peak pressure at each ceiling sensor from every step, against the peak of the same
  sensor sampled only at the output interval (what every-step sampling buys at impacts);
- the elevation difference with and without the ceiling near the crests (the paper's Fig. 6:
  "about 5 %"): every crest of the open-tank probe series above --crest-fraction of its
  largest, matched with the closed tank's maximum within +-0.1 s, as a relative difference;
- the energy budget of the closed run (tank work, dissipation, residual).

Writes OUT/ceiling_case.json and OUT/ceiling_fig6.png.

    python benchmarks/ceiling_case.py [--out runs/ceiling_case] [--dx 0.01] [--duration 50]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import h5py
import numpy as np

import jaxslosh
from jaxslosh.output.results import load_if_complete

CONFIGS = Path(__file__).parents[1] / "configs"


def _run(config: Path, out: Path, overrides: dict):
    scene = jaxslosh.load_scene(config, overrides)
    done = load_if_complete(out, scene)
    if done is not None:
        print(f"{scene.name}: reusing {out}")
        return done
    t0 = time.perf_counter()
    res = jaxslosh.run(scene, out=out, progress=True, plot=False)
    print(f"{scene.name}: {time.perf_counter() - t0:.0f} s")
    return res


def crest_differences(t, open_eta, closed_eta, fraction: float, window: float = 0.1):
    """(times, open crests, closed maxima, relative differences) at the open series' crests
    above ``fraction`` of its largest (local maxima, at least 0.5 s apart)."""
    top = fraction * open_eta.max()
    idx = [i for i in range(1, len(t) - 1)
           if open_eta[i] >= top and open_eta[i] >= open_eta[i - 1] and
           open_eta[i] > open_eta[i + 1]]
    crests = []
    for i in idx:
        if crests and t[i] - t[crests[-1]] < 0.5:
            if open_eta[i] > open_eta[crests[-1]]:
                crests[-1] = i
            continue
        crests.append(i)
    times, o, c = [], [], []
    for i in crests:
        near = np.abs(t - t[i]) <= window
        times.append(float(t[i]))
        o.append(float(open_eta[i]))
        c.append(float(closed_eta[near].max()))
    o, c = np.asarray(o), np.asarray(c)
    return np.asarray(times), o, c, (c - o) / o


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/ceiling_case")
    p.add_argument("--dx", type=float, default=0.01)
    p.add_argument("--duration", type=float, default=50.0)
    p.add_argument("--open-run", default=None,
                   help="use this completed run of configs/cuiliu_surge_0.9w1_open.toml")
    p.add_argument("--crest-fraction", type=float, default=0.5)
    p.add_argument("--json", default=None, help="also write the report here")
    args = p.parse_args()
    out = Path(args.out)
    over = {"numerics.dx": args.dx, "run.duration": args.duration}
    closed = _run(CONFIGS / "stress" / "ceiling_50s.toml", out / "closed", over)
    if args.open_run:   # a completed open-tank run, taken as it is
        open_ = jaxslosh.load_results(args.open_run)
    else:
        open_ = _run(CONFIGS / "cuiliu_surge_0.9w1_open.toml", out / "open", over)
    a = closed.attrs
    with h5py.File(closed.path, "r") as f:
        peak = f["sensors/peak_pressure"][()]
        sampled = f["sensors/pressure"][()]
        positions = f["sensors/position"][()]
        energy = {k: f["energy"][k][()] for k in f["energy"]}
        rebuilds = int(f["health/rebuilds"][()].sum())
    ceiling = np.flatnonzero(np.isclose(positions[:, 1], 1.05))
    sensors = []
    for s in range(len(positions)):
        k = int(np.argmax(peak[:, s]))
        sensors.append(dict(position=positions[s].tolist(), ceiling=bool(s in ceiling),
                            peak_every_step_pa=float(peak[k, s]),
                            peak_time_s=float(a["peak_pressure_time"][s]),
                            peak_output_sampled_pa=float(sampled[:, s].max())))
    t = closed.probe_time
    times, o, c, rel = crest_differences(t, open_.elevation[:, 0], closed.elevation[:, 0],
                                         args.crest_fraction)
    report = dict(
        scene="configs/stress/ceiling_50s.toml", dx=args.dx, duration_s=args.duration,
        n_fluid=int(a["n_fluid"]), n_wall=int(a["n_wall"]), steps=int(a["steps"]),
        neighbor_rebuilds=rebuilds, wall_time_s=float(a["wall_time_s"]),
        wall_time_open_s=float(open_.attrs["wall_time_s"]),
        max_density_error=float(a["max_density_error"]), max_mach=float(a["max_mach"]),
        max_particles_lost=int(a["max_particles_lost"]),
        final_particles_lost=int(a["final_particles_lost"]),
        max_particles_outside=int(a["max_particles_outside"]),
        final_particles_outside=int(closed.health["particles_outside"][-1]),
        sensors=sensors,
        peak_ceiling_pressure_pa=max(s["peak_every_step_pa"] for s in sensors if s["ceiling"]),
        crests=dict(times_s=times.tolist(), open_m=o.tolist(), closed_m=c.tolist(),
                    relative_difference=rel.tolist(),
                    mean_abs_relative_difference=float(np.mean(np.abs(rel))),
                    max_abs_relative_difference=float(np.max(np.abs(rel)))),
        elevation_rms_difference_m=float(np.sqrt(np.mean(
            (closed.elevation[:, 0] - open_.elevation[:, 0]) ** 2))),
        energy=dict(tank_work_j_per_m=float(energy["tank_work"][-1]),
                    dissipation_j_per_m=float(energy["dissipation"][-1]),
                    max_abs_residual_j_per_m=float(np.abs(energy["residual"]).max()),
                    max_abs_integration_error_j_per_m=float(
                        np.abs(energy["integration_error"]).max())),
    )
    out.mkdir(parents=True, exist_ok=True)
    text = json.dumps(report, indent=1)
    (out / "ceiling_case.json").write_text(text)
    if args.json:
        Path(args.json).write_text(text)
    print(text)
    _plot(out / "ceiling_fig6.png", t, open_.elevation[:, 0], closed.elevation[:, 0], times, rel)
    print(f"wrote {out / 'ceiling_case.json'} and {out / 'ceiling_fig6.png'}")


def _plot(png: Path, t, open_eta, closed_eta, times, rel) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(2, 1, figsize=(11, 6), sharex=True,
                                 gridspec_kw=dict(height_ratios=(3, 1)))
    ax.plot(t, open_eta, lw=0.9, label="open tank (no ceiling)")
    ax.plot(t, closed_eta, lw=0.9, label="closed tank, ceiling at H = 1.05 m")
    ax.axhline(0.45, color="k", ls=":", lw=0.8, label="ceiling (H - d = 0.45 m)")
    ax.set_ylabel("elevation at x = 0.05 m (m)")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("Cui & Liu (2008) Fig. 6: surge A = 0.032 m at 0.9 omega1, dx = 0.01")
    bx.plot(times, 100 * rel, "o", ms=3)
    bx.axhline(0, color="k", lw=0.5)
    bx.set_ylabel("crest difference (%)")
    bx.set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
