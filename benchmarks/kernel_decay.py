"""Mode 1 of the small-amplitude tank (configs/small_amplitude.toml) with each kernel: the
free decay's frequency error and damping ratio, and the lattice's initial imbalance, at one dx
(benchmarks/convergence.py's ``decay`` and ``imbalance``: an initial surface 10 mm
cos(pi x / l), no motion, 10 s from the lattice, fitted a exp(-xi omega t) cos(omega t + phi)
+ c at the probe 0.05 m from the wall).

Cases: the default Gaussian (C1, h / dx = 1.3) and the Wendland C2 at h / dx = 1.5 and 2.0,
with today's dissipation (the Antuono diffusion, alpha = 0.01, the walls' friction), and
inviscid (no diffusion, alpha = 0, wall_viscosity = 0: linear theory's mode 1 is undamped
and omega_1 is exact), for the Gaussian also at h / dx = 1.0. Each decay row also carries
the fit of the liquid's centre of mass x_c per window of the run (``centre_of_mass``: the
whole 10 s and its thirds), which needs no probe and shows whether the frequency error is
there from the start or grows. ``--set KEY=VALUE`` (repeatable) changes the scene of every
case (another tank: ``tank.length``, ``fluid.depth``, ``tank.height``; another amplitude:
``initial.surface_amplitude``); the rows then carry the overrides (``set``). One JSON line
per row.

    python benchmarks/kernel_decay.py [--dx 0.04] [--cases ...] [--set KEY=VALUE ...]
        [--no-imbalance] [--json docs/kernel_decay.json]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from jaxslosh.scene import parse_override

sys.path.insert(0, str(Path(__file__).parent))
import convergence  # noqa: E402  (benchmarks/convergence.py)
from _report import report  # noqa: E402

INVISCID = {"numerics.density_diffusion": "none", "numerics.alpha": 0.0,
            "numerics.wall_viscosity": 0.0}
WENDLAND = {"numerics.kernel": "wendland_c2"}
# From the lattice with the paper's walls, as measured (the scene itself settles and is
# free-slip since 2026-12-24).
PAPER = {"numerics.settle": 0.0, **convergence.PAPER_WALLS}
CASES = {
    "gaussian_c1_h1.3": PAPER,
    "gaussian_c1_h1.3_inviscid": {**PAPER, **INVISCID},
    "gaussian_c1_h1.0_inviscid": {**PAPER, **INVISCID, "numerics.h_over_dx": 1.0},
    "wendland_c2_h1.5": {**PAPER, **WENDLAND, "numerics.h_over_dx": 1.5},
    "wendland_c2_h1.5_inviscid": {**PAPER, **WENDLAND, **INVISCID, "numerics.h_over_dx": 1.5},
    "wendland_c2_h2.0": {**PAPER, **WENDLAND, "numerics.h_over_dx": 2.0},
}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.04)
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="scene override for every case (repeatable)")
    ap.add_argument("--no-imbalance", action="store_true",
                    help="skip the lattice's initial imbalance rows")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    extra = dict(parse_override(o) for o in args.set)
    if "fluid.depth" in extra and not any(k.startswith("sensors.") for k in extra):
        # the scene's wall sensor sits at z = 0.3 m: keep it under water in a shallower tank
        extra["sensors.positions"] = [[0.0, 0.5 * float(extra["fluid.depth"])]]
    out = Path(tempfile.mkdtemp(prefix="kernel-decay-"))

    def rows():
        for name in args.cases:
            convergence.VARIANTS[name] = {**CASES[name], **extra}
            tag = {"set": args.set} if args.set else {}
            if not args.no_imbalance:
                yield {**convergence.imbalance(args.dx, convergence.VARIANTS[name]),
                       "variant": name, **tag}
            yield {**convergence.decay(args.dx, name, out), **tag}

    report(rows(), args.json)


if __name__ == "__main__":
    main()
