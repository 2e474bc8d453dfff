"""Still water: the side-wall sensors against rho g (d - z), with the defaults and with every
option on (issue 19's still-water goal; the test is
tests/test_hydrostatics.py::test_wall_sensors_read_the_hydrostatic_pressure_with_every_option).

The scene is the test suite's small tank (tests/helpers.py: 0.8 m long, 0.3 m of water) at
rest, float32, with sensors on the left wall at ``--heights`` (m above the bottom). "every
option" switches on everything in [numerics], [sensors] and [damping] that a still tank could
be disturbed by (tests/test_hydrostatics.py EVERY_OPTION: antuono density diffusion, the spray
rule, the Balsara switch, laminar and Smagorinsky viscosity, the walls' contact, 0.5 s of
settling, 2 cm sensor faces read by their wetted share, the boundary layers of a 62 mm
breadth). For each dx and set, one JSON line: the largest |p / (rho g (d - z)) - 1| over the
outputs at t >= ``--after`` s and its mean, per sensor, and the run's wall time.

    python benchmarks/still_wall_pressure.py [--dx 0.025 0.0125] [--duration 3] [--after 2]
        [--heights 0.05 0.1 0.15 0.2 0.25] [--json FILE]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import jaxslosh

ROOT = Path(__file__).parents[1]
sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(ROOT / "tests"))
from _report import report  # noqa: E402
from test_hydrostatics import EVERY_OPTION  # noqa: E402

from helpers import make_scene  # noqa: E402  (the suite's small scenes)

DEFAULTS = {"numerics": {"dtype": "float32", "density_diffusion": "antuono",
                         "spray_ambient": True}}


def rows(args):
    heights = np.asarray(args.heights, float)
    for dx in args.dx:
        for label, options in (("defaults", DEFAULTS), ("every option", EVERY_OPTION)):
            scene = make_scene(
                numerics={**options["numerics"], "dx": dx},
                sensors={"positions": [[0.0, z] for z in heights],
                         **options.get("sensors", {})},
                damping=options.get("damping"),
                run={"duration": args.duration, "output_interval": 0.05})
            start = time.perf_counter()
            with tempfile.TemporaryDirectory() as out:
                res = jaxslosh.run(scene, out=out, progress=False, plot=False)
            wall = time.perf_counter() - start
            late = res.probe_time >= args.after
            head = scene.fluid.density * scene.fluid.gravity * (scene.fluid.depth - heights)
            ratio = res.pressure[late] / head - 1.0
            yield {"dx": dx, "options": label, "heights_m": heights.tolist(),
                   "depth_below_surface_dx": ((scene.fluid.depth - heights) / dx).round(2).tolist(),
                   "max_abs_error": np.abs(ratio).max(axis=0).round(5).tolist(),
                   "mean_error": ratio.mean(axis=0).round(5).tolist(),
                   "after_s": args.after, "duration_s": args.duration,
                   "particles_lost": int(res.health["particles_lost"].max()),
                   "wall_s": round(wall, 1)}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--dx", type=float, nargs="+", default=[0.025, 0.0125])
    p.add_argument("--duration", type=float, default=3.0, help="simulated time (s)")
    p.add_argument("--after", type=float, default=2.0, help="compare from this time on (s)")
    p.add_argument("--heights", type=float, nargs="+", default=[0.05, 0.1, 0.15, 0.2, 0.25])
    p.add_argument("--json", help="write the rows to this file")
    args = p.parse_args(argv)
    report(rows(args), args.json)


if __name__ == "__main__":
    main()
