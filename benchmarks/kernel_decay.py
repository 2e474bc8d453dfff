"""Mode 1 of the small-amplitude tank (configs/small_amplitude.toml) with each kernel: the
free decay's frequency error and damping ratio, and the lattice's initial imbalance, at one dx
(benchmarks/convergence.py's ``decay`` and ``imbalance``: an initial surface 10 mm
cos(pi x / l), no motion, 10 s from the lattice, fitted a exp(-xi omega t) cos(omega t + phi)
+ c at the probe 0.05 m from the wall).

Cases: the default Gaussian (C1, h / dx = 1.3) and the Wendland C2 at h / dx = 1.5 and 2.0,
with today's dissipation (the Antuono diffusion, alpha = 0.01, the walls' friction), and
inviscid (no diffusion, alpha = 0, wall_viscosity = 0: linear theory's mode 1 is undamped
and omega_1 is exact), for the Gaussian also at h / dx = 1.0. One JSON line per row.

    python benchmarks/kernel_decay.py [--dx 0.04] [--json docs/kernel_decay.json]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import convergence  # noqa: E402  (benchmarks/convergence.py)
from _report import report  # noqa: E402

INVISCID = {"numerics.density_diffusion": "none", "numerics.alpha": 0.0,
            "numerics.wall_viscosity": 0.0}
WENDLAND = {"numerics.kernel": "wendland_c2"}
CASES = {
    "gaussian_c1_h1.3": {"numerics.settle": 0.0},
    "gaussian_c1_h1.3_inviscid": INVISCID,
    "gaussian_c1_h1.0_inviscid": {**INVISCID, "numerics.h_over_dx": 1.0},
    "wendland_c2_h1.5": {**WENDLAND, "numerics.h_over_dx": 1.5},
    "wendland_c2_h1.5_inviscid": {**WENDLAND, **INVISCID, "numerics.h_over_dx": 1.5},
    "wendland_c2_h2.0": {**WENDLAND, "numerics.h_over_dx": 2.0},
}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.04)
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    out = Path(tempfile.mkdtemp(prefix="kernel-decay-"))

    def rows():
        for name in args.cases:
            convergence.VARIANTS[name] = CASES[name]
            yield {**convergence.imbalance(args.dx, CASES[name]), "variant": name}
            yield convergence.decay(args.dx, name, out)

    report(rows(), args.json)


if __name__ == "__main__":
    main()
