"""How still a tank at rest stays: the symmetric and antisymmetric motion of the free surface
after the settling (issue 20's small-amplitude floor, docs/models.md).

The scene is configs/small_amplitude.toml with the surge off (A = 1e-12 m), settled for
``--settle`` s (numerics.settle), then ``--duration`` s at rest, with three probes: 0.05 m from
each wall and at mid-tank. Mirror symmetry splits the wall probes' readings into a symmetric
part (their mean: modes 2, 4, ... and a change of the mean level) and an antisymmetric one
(half their difference: modes 1, 3, ...). Each run prints one JSON line per window of the run
(``--windows``, s): the antisymmetric part's standard deviation, the symmetric part's mean and
standard deviation, and the mid-tank probe's mean and standard deviation (mm), and the energy
budget from t = 0 to the window's end (J/m: the liquid's KE + PE + EC change, the viscous
dissipation, the diffusion's work, the residual; :func:`energy_since_start`). An exact
scheme reads zero throughout; a float64 run of this mirror-symmetric lattice keeps the
antisymmetric part at zero to the bit, so float32 against float64 tells round-off's share.

With ``--rows`` it reports instead, for the settled state itself (no run after it), each
particle row from the free surface down: the density's excess over the continuum's
hydrostatic density rho0 (1 + rho0 g (d - z) / B)^(1/gamma) and the density diffusion's rate
there (kg/m^3 and kg/m^3/s, row means). A diffusion whose still state is a fixed point has
zero rate in every row.

    python benchmarks/still_water.py [--dx 0.04] [--dtype float32 float64]
        [--diffusion antuono none] [--alpha 0.002] [--delta 0.1] [--settle 1] [--duration 4]
        [--rows N] [--json FILE]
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


def still_scene(dx: float, dtype: str, diffusion: str, alpha: float, settle: float,
                delta: float, **extra):
    """The scene with the surge off and the paper's walls (numerics.wall_viscosity = 1, as
    measured; the scene file itself is free-slip since 2026-12-24), plus ``extra`` keys."""
    return jaxslosh.load_scene(CONFIG, {
        "numerics.dx": dx, "numerics.dtype": dtype, "numerics.density_diffusion": diffusion,
        "numerics.alpha": alpha, "numerics.delta": delta, "numerics.settle": settle,
        "numerics.wall_viscosity": 1.0, "surge.amplitude": 1e-12, **extra})


def still_run(dx: float, dtype: str, diffusion: str, alpha: float, settle: float,
              duration: float, windows: list[float], out: Path, delta: float = 0.1) -> list[dict]:
    scene = still_scene(dx, dtype, diffusion, alpha, settle, delta,
                        **{"run.duration": duration, "run.output_interval": 0.01})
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
                         mid_std_mm=round(float(e[w, 1].std()), 5),
                         **energy_since_start(res.energy, b)))
    return rows


def energy_since_start(energy: dict, at: float) -> dict:
    """The energy budget from t = 0 (the settled state) to the output nearest ``at`` (s), J per
    m of breadth: the change of the liquid's KE + PE + EC (negative: the liquid still
    settling), what the viscous terms dissipated (D), the density diffusion's work and the
    budget's residual (the wall treatment's energy error); {} without the budget."""
    if "kinetic" not in energy:
        return {}
    t = energy["time"]
    i = int(abs(t - at).argmin())
    total = energy["kinetic"] + energy["potential"] + energy["compression"]
    return dict(energy_change_j_per_m=round(float(total[i] - total[0]), 5),
                dissipation_j_per_m=round(float(energy["dissipation"][i]), 5),
                diffusion_work_j_per_m=round(float(energy["diffusion_work"][i]), 5),
                residual_j_per_m=round(float(energy["residual"][i]), 5))


def settled_rows(dx: float, dtype: str, diffusion: str, alpha: float, settle: float,
                 delta: float, n_rows: int) -> list[dict]:
    """The settled state's density excess over hydrostatics and diffusion rate, per particle
    row from the surface down (module docstring)."""
    import numpy as np

    from jaxslosh.engine.program import case_inputs
    from jaxslosh.sph.forces import density_from_pressure
    from jaxslosh.studies.run import make_simulation

    scene = still_scene(dx, dtype, diffusion, alpha, settle, delta)
    sim = make_simulation(scene, energy_budget=False)
    system = sim.system
    inputs = case_inputs(scene, system)
    start = system.all_positions(system.initial_position)
    settled = sim.settled(inputs, system.neighbors.allocate(start))
    nbrs = system.neighbors.allocate(system.all_positions(settled.position))
    _, rate, *_ = system.density_rates(system.params, settled.position, settled.velocity,
                                      settled.density, nbrs.idx)
    z = np.asarray(settled.position[:, 1])
    rho = np.asarray(settled.density)
    rate = np.zeros_like(rho) if rate is None else np.asarray(rate)
    rho0, g, depth = scene.fluid.density, scene.fluid.gravity, scene.fluid.depth
    excess = rho - np.asarray(density_from_pressure(rho0 * g * (depth - z), system.params))
    row = np.round((depth - z) / system.spacing[1] - 0.5).astype(int)   # 0: the top row
    out = []
    for k in range(n_rows):
        m = row == k
        out.append(dict(dx=dx, dtype=dtype, density_diffusion=diffusion, delta=delta,
                        alpha=alpha, settle_s=settle, row_from_top=k,
                        z_m=round(float(z[m].mean()), 4), particles=int(m.sum()),
                        density_excess=round(float(excess[m].mean()), 5),
                        diffusion_rate=round(float(rate[m].mean()), 4),
                        diffusion_rate_max=round(float(np.abs(rate[m]).max()), 4)))
    return out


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
    ap.add_argument("--rows", type=int, default=0, help="report the settled state's first "
                    "N particle rows from the surface instead of running (module docstring)")
    ap.add_argument("--json")
    ap.add_argument("--out")
    args = ap.parse_args(argv)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="still-water-"))

    def rows():
        for dx, dtype, diffusion, alpha, delta in itertools.product(
                args.dx, args.dtype, args.diffusion, args.alpha, args.delta):
            if args.rows:
                yield from settled_rows(dx, dtype, diffusion, alpha, args.settle, delta,
                                        args.rows)
            else:
                yield from still_run(dx, dtype, diffusion, alpha, args.settle, args.duration,
                                     args.windows, out, delta)

    report(rows(), args.json)


if __name__ == "__main__":
    main()
