"""Where linear and second-order modal theory stay valid, measured against coarse SPH.

A grid of surge amplitude A / l x frequency ratio omega / omega1 in the Faltinsen tank
(l = 1.73 m, d = 0.6 m, open, start from rest, probe 0.05 m from the left wall, 8 s): for each
point the crest (maximum probe elevation) of SPH at dx = 0.04 and of the two modal models.
A model is valid where its crest is within 10 % of SPH's. Where the SPH crest is below dx / 4
SPH itself is under-resolved (its probe error floor at dx = 0.04 is ~1 mm, measured on the
small-amplitude scene, so 10 % needs a crest of ~0.25 dx): there linear theory
is the better answer, the point is marked "unresolved" and left out of the boundary. Writes
validity.csv and
validity.png in --out, and prints the steepness (k1 x linear wall crest) below which each
model stayed valid: the thresholds of model = "auto" (jaxslosh/modal/solve.py) come from here.

    python benchmarks/validity.py [--out runs/validity] [--dx 0.04] [--duration 8]
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np

import jaxslosh
from jaxslosh.modal import choose_model

CONFIG = Path(__file__).parents[1] / "configs" / "faltinsen_T1.3.toml"
AMPLITUDES = (0.001, 0.003, 0.01, 0.02)          # A / l
RATIOS = (0.6, 0.8, 0.9, 1.1, 1.3, 1.5)           # omega / omega1


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/validity")
    p.add_argument("--dx", type=float, default=0.04)
    p.add_argument("--duration", type=float, default=8.0)
    p.add_argument("--from-csv", action="store_true",
                   help="redraw and summarise OUT/validity.csv without running anything")
    args = p.parse_args()
    out = Path(args.out)
    if args.from_csv:
        with (out / "validity.csv").open() as fh:
            rows = [{k: _num(v) for k, v in r.items()} for r in csv.DictReader(fh)]
        for row in rows:
            row["sph_resolved"] = bool(row["crest_sph"] >= 0.25 * args.dx)
        _summarise(out, rows, args.dx)
        return
    rows = []
    for a in AMPLITUDES:
        for r in RATIOS:
            over = {"surge.amplitude": a * 1.73, "surge.frequency_ratio": r,
                    "run.duration": args.duration, "numerics.dx": args.dx,
                    "run.snapshot_interval": 0.0, "name": f"A{a:g}_r{r:g}"}
            scene = jaxslosh.load_scene(CONFIG, over)
            row = dict(amplitude_over_l=a, frequency_ratio=r)
            choice = choose_model(scene)
            row["steepness"] = choice["steepness"]
            row["auto_choice"] = choice["model"]
            try:
                sph = jaxslosh.run(scene, out=out / scene.name / "sph", progress=False,
                                   plot=False)
                row["crest_sph"] = float(sph.elevation[:, 0].max())
            except jaxslosh.SimulationError as exc:
                row["crest_sph"] = math.nan
                print(f"{scene.name}: SPH failed: {exc}")
            for model in ("linear", "second_order"):
                res = jaxslosh.run(scene.replace(model=model), out=out / scene.name / model,
                                   progress=False, plot=False)
                crest = float(res.elevation[:, 0].max())
                row[f"crest_{model}"] = crest
                row[f"error_{model}"] = abs(crest / row["crest_sph"] - 1.0)
            row["sph_resolved"] = bool(row["crest_sph"] >= 0.25 * args.dx)
            rows.append(row)
            print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()},
                  flush=True)
    out.mkdir(parents=True, exist_ok=True)
    with (out / "validity.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    _summarise(out, rows, args.dx)


def _num(v: str):
    try:
        return float(v)
    except ValueError:
        return v


def _summarise(out: Path, rows, dx: float) -> None:
    resolved = [row for row in rows if row["sph_resolved"]]
    print(f"SPH resolved (crest >= dx/4) at {len(resolved)}/{len(rows)} points")
    for model in ("linear", "second_order"):
        bad = [row["steepness"] for row in resolved if not row[f"error_{model}"] <= 0.10]
        good = [row["steepness"] for row in resolved if row[f"error_{model}"] <= 0.10]
        edge = min(bad) if bad else math.inf
        print(f"{model}: valid (crest within 10 % of SPH) at {len(good)}/{len(resolved)} "
              "resolved points; "
              f"smallest steepness where it fails: {edge:.3f}; largest where valid: "
              f"{max(good) if good else math.nan:.3f}")
    _plot(out / "validity.png", rows)
    print(f"wrote {out / 'validity.csv'} and {out / 'validity.png'}")


def _plot(png: Path, rows) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True)
    for ax, model in zip(axes, ("linear", "second_order"), strict=True):
        err = np.array([[next(r for r in rows if r["amplitude_over_l"] == a
                              and r["frequency_ratio"] == q)[f"error_{model}"]
                         for q in RATIOS] for a in AMPLITUDES])
        resolved = np.array([[next(r for r in rows if r["amplitude_over_l"] == a
                                   and r["frequency_ratio"] == q)["sph_resolved"]
                              for q in RATIOS] for a in AMPLITUDES], bool)
        shown = np.where(resolved, 100 * err, np.nan)     # unresolved SPH: left blank
        im = ax.imshow(shown, origin="lower", cmap="RdYlGn_r", vmin=0, vmax=30, aspect="auto")
        for i, a in enumerate(AMPLITUDES):
            for j, q in enumerate(RATIOS):
                row = next(r for r in rows if r["amplitude_over_l"] == a
                           and r["frequency_ratio"] == q)
                label = f"{100 * err[i, j]:.0f}" if row["sph_resolved"] else "SPH\nunres."
                ax.text(j, i, f"{label}\nk1c={row['steepness']:.2f}", ha="center",
                        va="center", fontsize=7)
        ax.contour(np.where(resolved, 100 * err, 0.0), levels=[10], colors="k", linewidths=1.5)
        ax.set_xticks(range(len(RATIOS)), [f"{q:g}" for q in RATIOS])
        ax.set_yticks(range(len(AMPLITUDES)), [f"{a:g}" for a in AMPLITUDES])
        ax.set_xlabel("omega / omega1")
        ax.set_title(f"{model.replace('_', '-')}: crest error vs SPH (%)")
    axes[0].set_ylabel("A / l")
    fig.colorbar(im, ax=axes, label="% (black line: 10 %)")
    fig.savefig(png, dpi=110, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    main()
