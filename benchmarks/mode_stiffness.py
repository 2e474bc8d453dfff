"""Mode 1's stiffness as the SPH momentum equation sees it on the initial lattice, with no time
stepping: a static check of the spatial discretisation alone, per kernel.

The fluid particles of configs/small_amplitude.toml (the lattice of ``jaxslosh.sph.particles``,
the scene's wall particles) are displaced by +- eps times linear theory's mode-1 displacement
field, xi = grad Phi / (k sinh kd) with Phi = cos(kx) cosh(kz) (unit surface amplitude, z from
the bottom, k = pi / l), and given the pressure of linear theory at that instant of largest
displacement (velocity zero):

    p(x, z) = rho0 g (d - z) + rho0 omega_1^2 eps cos(kx) cosh(kz) / (k sinh kd)     (Pa)

under which the exact acceleration is -omega_1^2 eps xi. Densities follow from eq. (16)
inverted, masses are the lattice's; the wall particles take eq. (17) of the fluid pressures
(``--walls eq17``, the scheme's) or the same field (``analytic``). Eq. (8)'s pressure term plus
gravity gives each particle's acceleration a(eps); the Rayleigh quotient of its change,

    R = -<xi, a(eps) - a(-eps)> / (2 eps omega_1^2 <xi, xi>)      (<.,.>: sum over particles)

is (omega_SPH / omega_1)^2 of the lattice with a frozen particle arrangement: 1 for an exact
discretisation. ``bulk``, ``near_walls`` and ``top`` split R into the particles away from any
wall and the surface, within a kernel support of a wall, and within one of the surface;
``exact_shares`` is what an exact discretisation gives each (its share of sum |xi|^2).
A free decay (benchmarks/kernel_decay.py) adds what this leaves out: the pressure the
continuity equation (7) and eq. (16) produce, and the particle arrangement as it evolves.

``--snapshots RUN_DIR`` asks the same of the arrangements a finished run's particles were in
(its ``snapshots/`` in results.h5, for example a free decay with ``run.snapshot_interval``):
each snapshot's fluid positions, displaced about themselves by the same mode, with the run's
own particle masses, scene and kernel. Whether the particles' arrangement, not the
kernel's sums on the lattice, sets mode 1's stiffness is then a row per snapshot; the rows
also carry two measures of the arrangement (``arrangement``): the mean over the bulk of
h |sum_j V_j grad W_ij| (zero on a perfect lattice) and the spread of sum_j V_j W_ij.

``--wall-refinement R ...`` and ``--bottom-shift FRAC ...`` change the wall particles (finer
ones, or the bottom's moved along it against the fluid's columns): how much of mode 1's
stiffness is the wall's lattice, the registry of the fluid's bottom row against it.

    python benchmarks/mode_stiffness.py [--dx 0.04] [--eps 1e-4 0.01] [--walls eq17 analytic]
        [--wall-refinement 1 2 3] [--bottom-shift 0 0.25 0.5] [--set KEY=VALUE ...]
        [--snapshots RUN_DIR] [--json FILE]
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

import jaxslosh
from jaxslosh.runtime import float64
from jaxslosh.scene import parse_override
from jaxslosh.sph import kernels, particles
from jaxslosh.sph.boundaries import sensor_pressure, wall_particles
from jaxslosh.sph.forces import SPHParams, density_from_pressure

sys.path.insert(0, str(Path(__file__).parent))
from _report import report  # noqa: E402

CONFIG = Path(__file__).parents[1] / "configs" / "small_amplitude.toml"
CASES = {"gaussian_c1_h1.3": ("gaussian_c1", 1.3), "gaussian_c1_h1.0": ("gaussian_c1", 1.0),
         "wendland_c2_h1.5": ("wendland_c2", 1.5), "wendland_c2_h1.3": ("wendland_c2", 1.3),
         "wendland_c2_h2.0": ("wendland_c2", 2.0)}


def stiffness(scene, eps: float, walls: str, positions=None, wall_refinement: int = 1,
              bottom_shift: float = 0.0) -> dict:
    """R and its parts (module docstring) for ``scene`` at displacement amplitude ``eps`` (m),
    about the initial lattice of a flat surface or about ``positions`` (Nf, 2), m, with the
    scene's own particle masses. ``wall_refinement`` r: wall particles at the fluid spacing
    over r in both directions (r times the layers, each of 1 / r^2 the volume: a smoother
    wall); ``bottom_shift``: the bottom's wall particles moved along it by this fraction of
    the fluid spacing sx (0.5: staggered against the fluid's columns instead of under them)."""
    if positions is None:
        fluid = particles.initial_fluid(scene.replace(**{"initial.surface_amplitude": 0.0}))
        xf = fluid.position
    else:
        fluid = particles.initial_fluid(scene)
        xf = np.asarray(positions, dtype=float)
    mass = fluid.mass
    sx, sz = fluid.spacing
    xw = wall_particles(scene.tank.length, scene.tank.height,
                        (sx / wall_refinement, sz / wall_refinement),
                        scene.wall_layers * wall_refinement, scene.tank.ceiling)
    xw[xw[:, 1] < 0.0, 0] += bottom_shift * sx
    wall_volume = sx * sz / wall_refinement**2
    nf = len(xf)
    l, d = scene.tank.length, scene.fluid.depth
    rho0, g = scene.fluid.density, scene.fluid.gravity
    k = math.pi / l
    omega2 = g * k * math.tanh(k * d)
    h, kind = scene.smoothing_length, scene.numerics.kernel
    params = SPHParams(h=h, rho0=rho0, c0=scene.sound_speed, alpha=0.0, beta=0.0, kernel=kind)

    def density(p):                                   # eq. (16) inverted
        return np.asarray(density_from_pressure(p, params))
    reach = scene.kernel_support
    xi = np.stack([-np.sin(k * xf[:, 0]) * np.cosh(k * xf[:, 1]),
                   np.cos(k * xf[:, 0]) * np.sinh(k * xf[:, 1])], axis=-1) / math.sinh(k * d)
    pairs = cKDTree(np.concatenate([xf, xw])).query_pairs(reach + 2.0 * eps,
                                                          output_type="ndarray")
    i = np.concatenate([pairs[:, 0], pairs[:, 1]])
    j = np.concatenate([pairs[:, 1], pairs[:, 0]])
    i, j = i[i < nf], j[i < nf]                          # fluid rows, fluid and wall neighbours
    # Each wall particle's fluid neighbours, padded to (Nw, K) for eq. (17).
    wall_rows = cKDTree(xf).query_ball_point(xw, reach + 2.0 * eps)
    width = max(1, max(len(r) for r in wall_rows))
    wall_mask = np.array([[n < len(r) for n in range(width)] for r in wall_rows])
    wall_j = np.array([list(r) + [0] * (width - len(r)) for r in wall_rows], dtype=int)
    gravity = np.broadcast_to([0.0, -g], xw.shape)

    def field(x, e):
        return (rho0 * g * (d - x[:, 1]) + rho0 * omega2 * e * np.cos(k * x[:, 0])
                * np.cosh(k * x[:, 1]) / (k * math.sinh(k * d)))

    def acceleration(e):
        pos = xf + e * xi
        p_f = field(pos, e)
        if walls == "analytic":
            p_w = field(xw, e)
        else:                                 # eq. (17) with the body force (0, -g)
            p_w = np.asarray(sensor_pressure(xw, gravity, pos[wall_j], density(p_f)[wall_j],
                                             p_f[wall_j], wall_mask, h, kernel=kind)[0])
        p = np.concatenate([p_f, p_w])
        rho = density(p)
        # a wall particle's mass is rho_w V_w, as in the scheme (SPHSystem.acceleration)
        m = np.concatenate([mass, rho[nf:] * wall_volume])
        x = np.concatenate([pos, xw])
        dr = x[i] - x[j]
        factor = np.asarray(kernels.kernel_gradient_factor((dr**2).sum(-1), h, kind))
        coeff = -m[j] * (p[i] / rho[i] ** 2 + p[j] / rho[j] ** 2) * factor   # eq. (8)
        acc = np.zeros((nf, 2))
        np.add.at(acc, i, coeff[:, None] * dr)
        acc[:, 1] -= g
        return acc

    change = (acceleration(eps) - acceleration(-eps)) / (2.0 * eps)
    near_wall = (xf[:, 0] < reach) | (xf[:, 0] > l - reach) | (xf[:, 1] < reach)
    top = xf[:, 1] > d - reach
    norm = omega2 * float((xi * xi).sum())

    def part(sel):
        return float(-(xi[sel] * change[sel]).sum() / norm)

    ratio = part(slice(None))
    bulk = ~near_wall & ~top
    x = np.concatenate([xf, xw])
    vol = np.concatenate([mass / rho0, np.full(len(xw), wall_volume)])
    dr = x[i] - x[j]
    r2 = (dr**2).sum(-1)
    grad = np.zeros((nf, 2))
    np.add.at(grad, i, (vol[j] * np.asarray(kernels.kernel_gradient_factor(r2, h, kind)))[:, None]
              * dr)
    ksum = np.full(nf, float(kernels.kernel_from_r2(0.0, h, kind))) * vol[:nf]
    np.add.at(ksum, i, vol[j] * np.asarray(kernels.kernel_from_r2(r2, h, kind)))
    # The bottom row's registry with the bottom wall's columns (at (i + 1/2) sx, shifted by
    # bottom_shift): the circular mean of its particles' offset, as a fraction of sx in
    # [-1/2, 1/2), and its coherence (1: every particle at that offset).
    row = (xf[:, 1] < sz) & (xf[:, 0] > reach) & (xf[:, 0] < l - reach)
    phase = np.exp(2j * math.pi * (xf[row, 0] / sx - 0.5 - bottom_shift))
    arrangement = dict(zeroth_moment=float(h * np.linalg.norm(grad[bulk], axis=1).mean()),
                       kernel_sum_mean=float(ksum[bulk].mean()),
                       kernel_sum_sd=float(ksum[bulk].std()),
                       bottom_row_offset=float(np.angle(phase.mean()) / (2 * math.pi)),
                       bottom_row_coherence=float(abs(phase.mean())))
    weight = (xi * xi).sum(-1)
    # What an exact discretisation gives each region: its share of sum |xi|^2.
    exact = dict(bulk=float(weight[bulk].sum() / weight.sum()),
                 near_walls=float(weight[near_wall & ~top].sum() / weight.sum()),
                 top=float(weight[top].sum() / weight.sum()))
    return dict(R=ratio, omega_error=math.sqrt(ratio) - 1.0, bulk=part(bulk),
                near_walls=part(near_wall & ~top), top=part(top), exact_shares=exact,
                rest_bulk_az=float(acceleration(0.0)[bulk, 1].mean()), arrangement=arrangement)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, nargs="+", default=[0.04])
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--eps", type=float, nargs="+", default=[1e-4],
                    help="displacement amplitudes of the mode (m)")
    ap.add_argument("--walls", nargs="+", default=["eq17"], choices=["eq17", "analytic"])
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--wall-refinement", type=int, nargs="+", default=[1],
                    help="wall particles at the fluid spacing over R (R x the layers)")
    ap.add_argument("--bottom-shift", type=float, nargs="+", default=[0.0],
                    help="the bottom's wall particles moved along it by this fraction of sx")
    ap.add_argument("--snapshots", metavar="RUN_DIR",
                    help="the arrangements of a finished run's snapshots instead of the lattice")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    extra = dict(parse_override(o) for o in args.set)

    def snapshot_rows():
        run = jaxslosh.load_results(args.snapshots)
        scene = jaxslosh.scene_from_toml(run.attrs["config_toml"])
        for k in range(len(run.snapshot_times)):
            snap = run.snapshot(k)
            for walls in args.walls:
                for eps in args.eps:
                    yield dict(case=scene.numerics.kernel, h_over_dx=scene.numerics.h_over_dx,
                               dx=scene.numerics.dx, time_s=float(snap["time"]), eps=eps,
                               walls=walls, **stiffness(scene, eps, walls, snap["position"]))

    def rows():
        if args.snapshots:
            yield from snapshot_rows()
            return
        for dx in args.dx:
            for name in args.cases:
                kind, h_over_dx = CASES[name]
                scene = jaxslosh.load_scene(CONFIG, {"numerics.dx": dx, "numerics.kernel": kind,
                                                     "numerics.h_over_dx": h_over_dx, **extra})
                for walls, eps, refine, shift in itertools.product(
                        args.walls, args.eps, args.wall_refinement, args.bottom_shift):
                    yield dict(case=name, dx=dx, eps=eps, walls=walls, wall_refinement=refine,
                               bottom_shift=shift, **({"set": args.set} if args.set else {}),
                               **stiffness(scene, eps, walls, wall_refinement=refine,
                                           bottom_shift=shift))

    with float64():
        report(rows(), args.json)


if __name__ == "__main__":
    main()
