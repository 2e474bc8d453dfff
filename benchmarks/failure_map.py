"""Where each model fails, as a chart: linear, second-order and SPH over surge amplitude x
frequency ratio in the closed Cui & Liu tank, plus the SPH failures that can be provoked and
the message each one stops with.

The map. Tank l = 1.73 m, d = 0.6 m, H = 1.05 m with ceiling (0.45 m headroom), surge
x_s = A sin(omega t) for 10 s, probe 0.05 m from the left wall. SPH at --dx (default 0.04)
runs every point as one ``jaxslosh.sweep`` batch; linear and second-order theory
(``model = "linear" | "second_order"``) run each point. Verdicts:

- SPH: "failed" when a health check stopped the case (its cause is in the CSV), "lost" when
  particles went through a wall, "unresolved" when its crest is below dx / 4 (probe error floor
  ~1 mm at dx = 0.04: linear theory is then the better answer), else "valid".
- Linear / second order: "impact" when their wall crest reaches the ceiling (modal theory has
  no ceiling: beyond it the answer is wrong whatever the amplitude error), "invalid" when the
  crest at the probe is more than 10 % from a valid SPH crest, "valid" when within, "no
  reference" where SPH is not valid. Linear theory is unbounded at omega = omega1 (no damping):
  its crest grows like t there.

The provoked failures (``--provoke``) are scenes built to break SPH one way each; every one must
stop with a message naming the field or the step, time and cause, never a silent NaN:

- too large a time step: numerics.dt above the CFL / force limit (rejected before compute);
- too coarse a dx: fewer than 4 particles across the depth (rejected before compute);
- too low a sound speed for the flow: c0 = 8.09 m/s (sqrt(g d) / 0.3) with a resonant 0.25 m
  surge (the density error passes 20 % at run time: stopped with step, time and cause);
- no artificial viscosity in a violent flow (alpha = 0, resonant 0.1 m surge at the coarsest
  allowed c0): the tensile-instability regime (negative pressures, particle pairing, noise
  that grows); stopped by whichever health check it trips first;
- a particle escaping through the ceiling of a closed tank with low walls, with the paper's
  walls (numerics.wall_contact = "none": no contact turns it back). Spray thrown above an
  open tank is not a failure (it falls back in): the same surge with an open tank runs
  through.

Writes OUT/failure_map.csv, OUT/failure_map.png and OUT/provoked.md.

    python benchmarks/failure_map.py [--out runs/failure_map] [--dx 0.04] [--duration 10]
                                     [--provoke | --provoke-only] [--from-csv]
"""

from __future__ import annotations

import argparse
import csv
import math
import time
from pathlib import Path

import numpy as np

import jaxslosh
from jaxslosh.output.results import load_results
from jaxslosh.scene import SceneError

CONFIG = Path(__file__).parents[1] / "configs" / "cuiliu_surge_0.9w1.toml"
AMPLITUDES = (0.002, 0.005, 0.01, 0.02, 0.032, 0.05, 0.1)     # m
RATIOS = (0.7, 0.8, 0.9, 0.95, 1.0, 1.05, 1.1, 1.2)             # omega / omega1
VERDICT_COLOUR = {"valid": "#4caf50", "unresolved": "#bdbdbd", "no reference": "#e0e0e0",
                  "invalid": "#ff9800", "impact": "#e53935", "failed": "#212121",
                  "lost": "#8e24aa"}


def _base(dx: float, duration: float):
    return jaxslosh.load_scene(CONFIG, {"numerics.dx": dx, "run.duration": duration,
                                        "run.snapshot_interval": 0.0, "name": "failure_map",
                                        "sensors.positions": []})


def run_map(out: Path, dx: float, duration: float) -> list[dict]:
    base = _base(dx, duration)
    sweep_scene = jaxslosh.load_scene(CONFIG, {
        "numerics.dx": dx, "run.duration": duration, "run.snapshot_interval": 0.0,
        "name": "failure_map", "sensors.positions": [],
        "sweep.surge.amplitude": list(AMPLITUDES),
        "sweep.surge.frequency_ratio": list(RATIOS)})
    t0 = time.perf_counter()
    try:
        sph = jaxslosh.sweep(sweep_scene, out=out / "sph", progress=True, plot=False)
    except jaxslosh.SweepError:
        sph = load_results(out / "sph")
    print(f"SPH sweep of {len(AMPLITUDES) * len(RATIOS)} cases: "
          f"{time.perf_counter() - t0:.0f} s")
    headroom = base.tank.height - base.fluid.depth
    rows = []
    for k in range(len(sph.labels)):
        a = float(sph.cases["surge.amplitude"][k])
        r = float(sph.cases["surge.frequency_ratio"][k])
        status = str(sph.cases["status"][k])
        crest = float(np.nanmax(sph.elevation[k, :, 0]))
        lost = float(np.nanmax(sph.health["particles_lost"][k]))
        row = dict(amplitude=a, frequency_ratio=r, sph_status=status, crest_sph=crest,
                   max_density_error=float(np.nanmax(sph.health["max_density_error"][k])),
                   particles_lost=lost)
        scene = base.replace(**{"surge.amplitude": a, "surge.frequency_ratio": r})
        for model in ("linear", "second_order"):
            res = jaxslosh.run(scene.replace(model=model), out=out / f"{model}_{k}",
                               progress=False, plot=False)
            row[f"crest_{model}"] = float(res.elevation[:, 0].max())
        judge(row, dx, headroom)
        rows.append(row)
        print({k2: (round(v, 4) if isinstance(v, float) else v) for k2, v in row.items()},
              flush=True)
    return rows


def write_csv(path: Path, rows: list[dict]) -> None:
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def judge(row: dict, dx: float, headroom: float) -> dict:
    """Set the verdicts of one point (module docstring). The probe reading cannot exceed the
    headroom (0.05 m from the wall, the liquid is stopped by the ceiling), so where SPH's crest
    reaches 95 % of it the flow strikes the ceiling and modal theory, which has none, is
    "impact" whatever its crest."""
    status = row["sph_status"]
    if not status.startswith("completed"):
        row["verdict_sph"] = "failed"
    elif row["particles_lost"] > 0:
        row["verdict_sph"] = "lost"
    elif row["crest_sph"] < 0.25 * dx:
        row["verdict_sph"] = "unresolved"
    else:
        row["verdict_sph"] = "valid"
    ceiling_hit = row["crest_sph"] >= 0.95 * headroom
    for model in ("linear", "second_order"):
        c = row[f"crest_{model}"]
        if c >= headroom or ceiling_hit:
            verdict = "impact"
        elif row["verdict_sph"] != "valid":
            verdict = "no reference"
        else:
            verdict = "valid" if abs(c / row["crest_sph"] - 1.0) <= 0.10 else "invalid"
        row[f"verdict_{model}"] = verdict
    return row


def plot_map(png: Path, rows: list[dict], dx: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    fig, axes = plt.subplots(1, 3, figsize=(16, 4.8), sharey=True)
    for ax, model in zip(axes, ("linear", "second_order", "sph"), strict=True):
        for i, a in enumerate(AMPLITUDES):
            for j, q in enumerate(RATIOS):
                row = next(r for r in rows if math.isclose(r["amplitude"], a)
                           and math.isclose(r["frequency_ratio"], q))
                verdict = row[f"verdict_{model}"]
                ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1,
                                           color=VERDICT_COLOUR[verdict]))
                if model == "sph":
                    text = f"{row['crest_sph'] * 100:.1f} cm" if verdict != "failed" else "fail"
                else:
                    c = row[f"crest_{model}"]
                    text = (f"{100 * (c / row['crest_sph'] - 1):+.0f}%"
                            if verdict in ("valid", "invalid") else f"{c * 100:.0f} cm")
                ax.text(j, i, text, ha="center", va="center", fontsize=7,
                        color="white" if verdict in ("failed", "impact", "lost") else "black")
        ax.set_xlim(-0.5, len(RATIOS) - 0.5)
        ax.set_ylim(-0.5, len(AMPLITUDES) - 0.5)
        ax.set_xticks(range(len(RATIOS)), [f"{q:g}" for q in RATIOS])
        ax.set_yticks(range(len(AMPLITUDES)), [f"{a:g}" for a in AMPLITUDES])
        ax.set_xlabel("omega / omega1")
        title = {"linear": "linear theory (crest vs SPH)",
                 "second_order": "second-order theory (crest vs SPH)",
                 "sph": f"SPH dx = {dx:g} m (probe crest)"}[model]
        ax.set_title(title)
    axes[0].set_ylabel("surge amplitude A (m)")
    fig.legend(handles=[Patch(color=c, label=v) for v, c in VERDICT_COLOUR.items()],
               loc="lower center", ncol=len(VERDICT_COLOUR), frameon=False)
    fig.suptitle("Where each model fails: closed Cui & Liu tank (d = 0.6 m, 0.45 m headroom), "
                 "surge, 10 s", y=1.0)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(png, dpi=110, bbox_inches="tight")
    plt.close(fig)


PROVOKED = [
    ("too large a time step (numerics.dt 3x the CFL limit)",
     lambda dx: {"numerics.dt": 3 * _limit(dx)}),
    ("too coarse a dx (3 particles across the depth)",
     lambda dx: {"numerics.dx": 0.2}),
    ("too low a sound speed for the flow (c0 = 8.09 m/s = sqrt(g d) / 0.3, resonant 0.25 m "
     "surge)",
     lambda dx: {"numerics.sound_speed": 8.09, "surge.amplitude": 0.25,
                 "surge.frequency_ratio": 1.0, "numerics.cfl": 0.5,
                 "run.sound_speed_raises": 0}),
    ("no artificial viscosity in a violent flow (alpha = 0, resonant 0.1 m surge, c0 = 8.09 m/s)",
     lambda dx: {"numerics.alpha": 0.0, "numerics.sound_speed": 8.09, "surge.amplitude": 0.1,
                 "surge.frequency_ratio": 1.0, "numerics.cfl": 0.5,
                 "run.sound_speed_raises": 0}),
    ("a particle through the ceiling (the paper's walls, no wall contact; closed tank, "
     "0.7 m walls, resonant 0.15 m surge)",
     lambda dx: {"tank.ceiling": True, "tank.height": 0.7, "surge.amplitude": 0.15,
                 "surge.frequency_ratio": 1.0, "numerics.wall_contact": "none"}),
]


def _limit(dx: float) -> float:
    from jaxslosh.sph.integrate import time_step_limit

    return time_step_limit(_base(dx, 10.0))


def provoke(out: Path, dx: float, duration: float) -> list[tuple[str, str, str]]:
    results = []
    for what, overrides in PROVOKED:
        t0 = time.perf_counter()
        try:
            scene = _base(dx, duration).replace(**overrides(dx))
            jaxslosh.run(scene, out=out / "provoked" / str(len(results)), progress=False,
                         plot=False)
            kind, message = "not caught", "the run completed"
        except SceneError as exc:
            kind, message = "rejected before compute", str(exc)
        except jaxslosh.SimulationError as exc:
            kind, message = "stopped at run time", str(exc)
        results.append((what, kind, message))
        print(f"{what}: {kind} after {time.perf_counter() - t0:.1f} s\n    {message}", flush=True)
    lines = ["| provoked failure | caught | message |", "|---|---|---|"]
    lines += [f"| {w} | {k} | `{m}` |" for w, k, m in results]
    (out / "provoked.md").write_text("\n".join(lines) + "\n")
    return results


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/failure_map")
    p.add_argument("--dx", type=float, default=0.04)
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--provoke", action="store_true", help="also run the provoked failures")
    p.add_argument("--from-csv", action="store_true", help="redraw OUT/failure_map.csv")
    p.add_argument("--provoke-only", action="store_true", help="only the provoked failures")
    args = p.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.provoke_only:
        provoke(out, args.dx, args.duration)
        print(f"wrote {out / 'provoked.md'}")
        return
    if args.from_csv:
        base = _base(args.dx, args.duration)
        with (out / "failure_map.csv").open() as fh:
            rows = [judge({k: (float(v) if k in ("amplitude", "frequency_ratio") or
                               k.startswith(("crest", "max_", "particles")) else v)
                           for k, v in r.items()}, args.dx, base.tank.height - base.fluid.depth)
                    for r in csv.DictReader(fh)]
    else:
        rows = run_map(out, args.dx, args.duration)
    write_csv(out / "failure_map.csv", rows)
    plot_map(out / "failure_map.png", rows, args.dx)
    for model in ("linear", "second_order", "sph"):
        counts = {}
        for r in rows:
            counts[r[f"verdict_{model}"]] = counts.get(r[f"verdict_{model}"], 0) + 1
        print(f"{model}: " + ", ".join(f"{v} {n}" for v, n in sorted(counts.items())))
    print(f"wrote {out / 'failure_map.csv'} and {out / 'failure_map.png'}")
    if args.provoke:
        provoke(out, args.dx, args.duration)
        print(f"wrote {out / 'provoked.md'}")


if __name__ == "__main__":
    main()
