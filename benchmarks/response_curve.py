"""Response curve: maximum probe elevation against the surge frequency ratio, SPH and linear
theory on one plot (configs/response_curve.toml, 17 ratios in 0.7-1.3).

    python benchmarks/response_curve.py [--dx 0.04] [--out runs/response]

Writes docs/img/response_curve.png and docs/response_curve.csv. Runs already in --out are
reused (delete them to rerun).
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


def _sweep(out: Path, overrides: list[str]):
    scene = jaxslosh.load_scene(ROOT / "configs/response_curve.toml", overrides)
    return load_if_complete(out, scene) or jaxslosh.sweep(scene, out=out)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.04)
    ap.add_argument("--out", default="runs/response")
    args = ap.parse_args(argv)
    out = Path(args.out)
    sph = _sweep(out / "sph", [f"numerics.dx={args.dx}"])
    lin = _sweep(out / "linear", ['model="linear"'])
    ratio = sph.cases["surge.frequency_ratio"]
    e_sph = np.nanmax(sph.elevation[:, :, 0], axis=1)
    e_lin = np.nanmax(lin.elevation[:, :, 0], axis=1)
    with open(ROOT / "docs/response_curve.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frequency_ratio", "max_elevation_sph_m", "max_elevation_linear_m"])
        for r, a, b in zip(ratio, e_sph, e_lin, strict=True):
            w.writerow([f"{r:.4f}", f"{a:.4f}", f"{b:.4f}"])
            print(f"{r:7.4f}  SPH {a:7.4f} m  linear {b:7.4f} m")
    scene = jaxslosh.load_scene(ROOT / "configs/response_curve.toml")
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.plot(ratio, e_sph, "o-", label=f"SPH, dx = {args.dx:g} m")
    ax.plot(ratio, e_lin, "s--", label="linear modal theory")
    headroom = scene.tank.height - scene.fluid.depth
    ax.axhline(headroom, color="0.5", lw=0.8, ls=":", label="ceiling")
    ax.set_xlabel("surge frequency ratio omega / omega1")
    ax.set_ylabel("max elevation at x = 0.05 m (m)")
    ax.set_title(f"Surge A = {scene.surge.amplitude:g} m, {scene.run.duration:g} s from a "
                 "sine start", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    png = ROOT / "docs/img/response_curve.png"
    fig.savefig(png, dpi=80)
    print(f"wrote {png} and docs/response_curve.csv")


if __name__ == "__main__":
    main()
