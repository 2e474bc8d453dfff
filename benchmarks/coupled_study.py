"""The paper's coupled surge-pitch study (section 4, Fig. 7) for two rotation centres.

    python benchmarks/coupled_study.py [--dx 0.03] [--duration 40] [--out runs/coupled]

Runs configs/cuiliu_coupled.toml (its five cases plus pure pitch at 90 and 180 deg, for the
superposition) as one SPH sweep per rotation centre (the bottom centre, the
default, and the still-surface centre; the paper does not say which it used) and in linear
theory, then writes

- docs/img/coupled_study.png: the five panels of the paper's Fig. 7 (shared time axis), SPH
  with both centres;
- docs/coupled_study.csv and a Markdown table on stdout: the maximum elevation of each case,
  and for the coupled cases the maximum of the linear superposition of the single-motion SPH
  cases (pure surge + pure pitch at the same phase).

Runs already in --out are reused (delete them to rerun).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxslosh  # noqa: E402
from jaxslosh.output.results import load_if_complete  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PANELS = ["pure surge", "pure pitch", "coupled, 0 deg", "coupled, 90 deg", "coupled, 180 deg"]
PURE_PITCH = {"coupled, 0 deg": "pure pitch", "coupled, 90 deg": "pure pitch, 90 deg",
              "coupled, 180 deg": "pure pitch, 180 deg"}


# The paper's five cases, plus pure pitch at 90 and 180 deg for the superposition.
WITH_SUPERPOSITION = {
    "sweep.labels": PANELS + ["pure pitch, 90 deg", "pure pitch, 180 deg"],
    "sweep.surge.amplitude": [0.005, 0.0, 0.005, 0.005, 0.005, 0.0, 0.0],
    "sweep.pitch.amplitude_deg": [0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
    "sweep.pitch.phase_deg": [0.0, 0.0, 0.0, 90.0, 180.0, 90.0, 180.0],
}


def _sweep(out: Path, overrides: list[str]):
    scene = jaxslosh.load_scene(ROOT / "configs/cuiliu_coupled.toml", overrides)
    scene = scene.replace(**WITH_SUPERPOSITION)
    return load_if_complete(out, scene) or jaxslosh.sweep(scene, out=out)


def maxima(res) -> dict[str, float]:
    """Max elevation per case, and of the superposition surge + pitch for the coupled ones."""
    e = {label: res.elevation[i, :, 0] for i, label in enumerate(res.labels)}
    out = {label: float(np.nanmax(v)) for label, v in e.items()}
    for coupled, pitch in PURE_PITCH.items():
        out[f"superposition {coupled[9:]}"] = float(np.nanmax(e["pure surge"] + e[pitch]))
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.03)
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--out", default="runs/coupled")
    args = ap.parse_args(argv)
    out = Path(args.out)
    base = [f"numerics.dx={args.dx}", f"run.duration={args.duration}"]
    runs = {
        "SPH, bottom centre": _sweep(out / "bottom", base + ['pitch.center="bottom"']),
        "SPH, surface centre": _sweep(out / "surface", base + ['pitch.center="surface"']),
        "linear, bottom centre": _sweep(out / "linear_bottom",
                                        base + ['model="linear"', 'pitch.center="bottom"']),
        "linear, surface centre": _sweep(out / "linear_surface",
                                         base + ['model="linear"', 'pitch.center="surface"']),
    }
    table = {name: maxima(res) for name, res in runs.items()}
    rows = list(next(iter(table.values())))
    (ROOT / "docs").mkdir(exist_ok=True)
    with open(ROOT / "docs/coupled_study.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["case"] + [f"max elevation (m), {n}" for n in table])
        for r in rows:
            w.writerow([r] + [f"{table[n][r]:.4f}" for n in table])
    print(f"Maximum elevation at x = 0.05 m over {args.duration:g} s, SPH at dx = {args.dx:g}\n")
    print("| case | " + " | ".join(table) + " |")
    print("|---|" + "---|" * len(table))
    for r in rows:
        print(f"| {r} | " + " | ".join(f"{table[n][r]:.4f}" for n in table) + " |")

    fig, axes = plt.subplots(5, 1, figsize=(9, 10), sharex=True)
    styles = {"SPH, bottom centre": dict(color="C0", lw=1.1),
              "SPH, surface centre": dict(color="C3", lw=0.9, ls="--")}
    for ax, label in zip(axes, PANELS, strict=True):
        for name, style in styles.items():
            res = runs[name]
            i = res.labels.index(label)
            ax.plot(res.time, res.elevation[i, :, 0], label=name, **style)
        ax.axhline(0.0, color="0.7", lw=0.5)
        ax.set_title(f"({'abcde'[PANELS.index(label)]}) {label}", loc="left", fontsize=9)
        ax.set_ylabel("elev. (m)")
    axes[0].legend(fontsize=8, loc="upper left")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"Coupled surge (0.005 m, 0.95 omega1) and pitch (1 deg, 0.9 omega1), "
                 f"probe 0.05 m from the left wall; SPH dx = {args.dx:g}", fontsize=10)
    fig.tight_layout()
    png = ROOT / "docs/img/coupled_study.png"
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=80)
    from PIL import Image  # a 64-colour palette keeps the committed PNG small

    Image.open(png).convert("RGB").quantize(64).save(png, optimize=True)
    print(f"\nwrote {png} and docs/coupled_study.csv")


if __name__ == "__main__":
    main()
