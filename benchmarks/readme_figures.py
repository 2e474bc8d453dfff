"""The README's small figures of the default scene: docs/img/probe_vs_record.png (the probe
0.05 m from the wall against the Faltinsen record) and docs/img/snapshot.png (the particles
at the highest crest, coloured by pressure).

    python benchmarks/readme_figures.py [--dx 0.02] [--out runs/readme]

The other README figures come from their own scripts: coupled_study.py (coupled_study.png),
response_curve.py (response_curve.png), validity.py (validity.png) and
``jaxslosh chart speed-accuracy`` (speed_accuracy.png). A finished run of the same scene in
--out is reused.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxslosh  # noqa: E402
from jaxslosh.output.records import compare, load_record, resolve_record  # noqa: E402
from jaxslosh.output.results import load_if_complete  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.02)
    ap.add_argument("--out", default="runs/readme")
    args = ap.parse_args(argv)
    out = Path(args.out) / f"faltinsen_dx{args.dx:g}"
    scene = jaxslosh.load_scene(ROOT / "configs/faltinsen_T1.3.toml",
                                {"numerics.dx": args.dx, "run.snapshot_interval": 0.1})
    # a finished run of exactly this scene (the resolved TOML) is reused, any other re-run
    res = load_if_complete(out, scene) or jaxslosh.run(scene, out=out, plot=False)
    t_r, e_r = load_record(resolve_record(scene.record.file, scene.source))
    m = compare(res.probe_time, res.elevation[:, 0], t_r, e_r, 0.0, 9.9)
    img = ROOT / "docs/img"
    fig, ax = plt.subplots(figsize=(8, 2.8))
    ax.plot(res.probe_time, res.elevation[:, 0], lw=1.2, label=f"jaxslosh SPH, dx = {args.dx:g} m")
    ax.plot(t_r, e_r, "k.", ms=3, label="Faltinsen et al. (2000), digitized")
    ax.set(xlabel="time (s)", ylabel="elevation (m)", xlim=(0, 9.9))
    ax.set_title(f"Probe 0.05 m from the wall: RMS {m['rms'] * 1000:.1f} mm, "
                 f"correlation {m['correlation']:.3f}", fontsize=10)
    ax.set_ylim(-0.16, 0.29)
    ax.legend(fontsize=8, loc="upper left", ncol=2)
    fig.tight_layout()
    fig.savefig(img / "probe_vs_record.png", dpi=80)
    plt.close(fig)

    k = int(np.argmax([np.max(res.snapshot(i)["position"][:, 1])
                       for i in range(len(res.snapshot_times))]))
    snap = res.snapshot(k)
    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.scatter(*res.wall_position.T, s=1, c="0.75", lw=0)
    dots = ax.scatter(*snap["position"].T, c=snap["pressure"] / 1000, s=2.5, lw=0,
                      cmap="viridis")
    fig.colorbar(dots, label="pressure (kPa)")
    ax.set(aspect="equal", xlabel="x (m)", ylabel="z (m)")
    ax.set_title(f"{res.attrs['n_fluid']} fluid particles at t = {snap['time']:.1f} s",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(img / "snapshot.png", dpi=80)
    plt.close(fig)
    print(f"wrote docs/img/probe_vs_record.png and docs/img/snapshot.png "
          f"(RMS {m['rms']:.4f} m, r = {m['correlation']:.3f})")


if __name__ == "__main__":
    main()
