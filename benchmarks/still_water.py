"""How still a tank at rest stays: the symmetric and antisymmetric motion of the free surface
after the settling (issue 20's small-amplitude floor, docs/models.md).

The scene is configs/small_amplitude.toml with the surge off (A = 1e-12 m), settled for
``--settle`` s (numerics.settle), then ``--duration`` s at rest, with three probes: 0.05 m from
each wall and at mid-tank. Mirror symmetry splits the wall probes' readings into a symmetric
part (their mean: modes 2, 4, ... and a change of the mean level) and an antisymmetric one
(half their difference: modes 1, 3, ...). Each run prints one JSON line per window of the run
(``--windows``, s): the antisymmetric part's standard deviation, the symmetric part's mean and
standard deviation, and the mid-tank probe's mean and standard deviation (mm). An exact
scheme reads zero throughout; a float64 run of this mirror-symmetric lattice keeps the
antisymmetric part at zero to the bit, so float32 against float64 tells round-off's share.

    python benchmarks/still_water.py [--dx 0.04] [--dtype float32 float64]
        [--diffusion antuono none] [--alpha 0.002] [--delta 0.1] [--settle 1] [--duration 4]
        [--json FILE]
"""

from __future__ import annotations

import argparse
import itertools
import sys
import tempfile
from pathlib import Path

import jaxslosh

sys.path.insert(0, str(Path(__file__).parent))
from _report import report  # noqa: E402

CONFIG = Path(__file__).parents[1] / "configs" / "small_amplitude.toml"


def still_run(dx: float, dtype: str, diffusion: str, alpha: float, settle: float,
              duration: float, windows: list[float], out: Path, delta: float = 0.1) -> list[dict]:
    scene = jaxslosh.load_scene(CONFIG, {
        "numerics.dx": dx, "numerics.dtype": dtype, "numerics.density_diffusion": diffusion,
        "numerics.alpha": alpha, "numerics.delta": delta, "numerics.settle": settle,
        "surge.amplitude": 1e-12, "run.duration": duration, "run.output_interval": 0.01})
    length = scene.tank.length
    scene = scene.replace(probes={"x": [0.05, 0.5 * length, length - 0.05]})
    res = jaxslosh.run(scene, out=out / f"still_{dx}_{dtype}_{diffusion}_{delta}_{alpha}_{settle}",
                       progress=False, plot=False)
    t, e = res.probe_time, res.elevation * 1e3                       # mm
    anti, sym = 0.5 * (e[:, 0] - e[:, 2]), 0.5 * (e[:, 0] + e[:, 2])
    rows = []
    for a, b in itertools.pairwise(windows):
        w = (t >= a) & (t < b)
        rows.append(dict(dx=dx, dtype=dtype, density_diffusion=diffusion, delta=delta,
                         alpha=alpha,
                         settle_s=settle, window_s=[a, b],
                         antisymmetric_std_mm=round(float(anti[w].std()), 5),
                         symmetric_mean_mm=round(float(sym[w].mean()), 5),
                         symmetric_std_mm=round(float(sym[w].std()), 5),
                         mid_mean_mm=round(float(e[w, 1].mean()), 5),
                         mid_std_mm=round(float(e[w, 1].std()), 5)))
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, nargs="+", default=[0.04])
    ap.add_argument("--dtype", nargs="+", default=["float32", "float64"],
                    choices=("float32", "float64"))
    ap.add_argument("--diffusion", nargs="+", default=["antuono", "none"],
                    choices=("none", "molteni", "fourtakas", "antuono"))
    ap.add_argument("--alpha", type=float, nargs="+", default=[0.002])
    ap.add_argument("--delta", type=float, nargs="+", default=[0.1],
                    help="numerics.delta, the density diffusion's coefficient")
    ap.add_argument("--settle", type=float, default=1.0)
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--windows", type=float, nargs="+", default=[0, 0.5, 1, 2, 3, 4])
    ap.add_argument("--json")
    ap.add_argument("--out")
    args = ap.parse_args(argv)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="still-water-"))

    def rows():
        for dx, dtype, diffusion, alpha, delta in itertools.product(
                args.dx, args.dtype, args.diffusion, args.alpha, args.delta):
            yield from still_run(dx, dtype, diffusion, alpha, args.settle, args.duration,
                                 args.windows, out, delta)

    report(rows(), args.json)


if __name__ == "__main__":
    main()
