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
wall and the surface, within a kernel support of a wall, and within one of the surface.
A free decay (benchmarks/kernel_decay.py) adds what this leaves out: the pressure the
continuity equation (7) and eq. (16) produce, and the particle arrangement as it evolves.

    python benchmarks/mode_stiffness.py [--dx 0.04] [--eps 1e-4 0.01] [--walls eq17 analytic]
        [--set KEY=VALUE ...] [--json FILE]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

import jaxslosh
from jaxslosh.runtime import float64
from jaxslosh.scene import parse_override
from jaxslosh.sph import kernels, particles

sys.path.insert(0, str(Path(__file__).parent))
from _report import report  # noqa: E402

CONFIG = Path(__file__).parents[1] / "configs" / "small_amplitude.toml"
CASES = {"gaussian_c1_h1.3": ("gaussian_c1", 1.3), "gaussian_c1_h1.0": ("gaussian_c1", 1.0),
         "wendland_c2_h1.5": ("wendland_c2", 1.5), "wendland_c2_h1.3": ("wendland_c2", 1.3),
         "wendland_c2_h2.0": ("wendland_c2", 2.0)}
GAMMA = 7.0


def stiffness(scene, eps: float, walls: str) -> dict:
    """R and its parts (module docstring) for ``scene`` at displacement amplitude ``eps`` (m)."""
    fluid = particles.initial_fluid(scene.replace(**{"initial.surface_amplitude": 0.0}))
    xf, mass = fluid.position, fluid.mass
    xw = particles.walls(scene, fluid.spacing)
    nf = len(xf)
    l, d = scene.tank.length, scene.fluid.depth
    rho0, g, c0 = scene.fluid.density, scene.fluid.gravity, scene.sound_speed
    tait_b = rho0 * c0**2 / GAMMA
    k = math.pi / l
    omega2 = g * k * math.tanh(k * d)
    h, kind = scene.smoothing_length, scene.numerics.kernel
    reach = scene.kernel_support
    xi = np.stack([-np.sin(k * xf[:, 0]) * np.cosh(k * xf[:, 1]),
                   np.cos(k * xf[:, 0]) * np.sinh(k * xf[:, 1])], axis=-1) / math.sinh(k * d)
    pairs = cKDTree(np.concatenate([xf, xw])).query_pairs(reach + 2.0 * eps,
                                                          output_type="ndarray")
    i = np.concatenate([pairs[:, 0], pairs[:, 1]])
    j = np.concatenate([pairs[:, 1], pairs[:, 0]])
    i, j = i[i < nf], j[i < nf]                          # fluid rows, fluid and wall neighbours
    wall_rows = cKDTree(xf).query_ball_point(xw, reach + 2.0 * eps)

    def field(x, e):
        return (rho0 * g * (d - x[:, 1]) + rho0 * omega2 * e * np.cos(k * x[:, 0])
                * np.cosh(k * x[:, 1]) / (k * math.sinh(k * d)))

    def acceleration(e):
        pos = xf + e * xi
        p_f = field(pos, e)
        if walls == "analytic":
            p_w = field(xw, e)
        else:                                 # eq. (17) with the body force (0, -g)
            p_w = np.zeros(len(xw))
            for b, rows in enumerate(wall_rows):
                rows = np.asarray(rows, dtype=int)
                if rows.size == 0:
                    continue
                r2 = ((xw[b] - pos[rows]) ** 2).sum(-1)
                w = np.asarray(kernels.kernel_from_r2(r2, h, kind))
                rho_f = rho0 * (1.0 + p_f[rows] / tait_b) ** (1.0 / GAMMA)
                carried = p_f[rows] + rho_f * g * (pos[rows, 1] - xw[b, 1])
                p_w[b] = max(float((w * carried).sum() / w.sum()), 0.0) if w.sum() > 0 else 0.0
        p = np.concatenate([p_f, p_w])
        rho = rho0 * (1.0 + p / tait_b) ** (1.0 / GAMMA)
        m = np.concatenate([mass, np.zeros(len(xw))])    # wall masses: as the fluid's (below)
        m[nf:] = rho[nf:] * fluid.spacing[0] * fluid.spacing[1]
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
    return dict(R=ratio, omega_error=math.sqrt(ratio) - 1.0, bulk=part(~near_wall & ~top),
                near_walls=part(near_wall & ~top), top=part(top),
                rest_bulk_az=float(acceleration(0.0)[~near_wall & ~top, 1].mean()))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, nargs="+", default=[0.04])
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--eps", type=float, nargs="+", default=[1e-4],
                    help="displacement amplitudes of the mode (m)")
    ap.add_argument("--walls", nargs="+", default=["eq17"], choices=["eq17", "analytic"])
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    extra = dict(parse_override(o) for o in args.set)

    def rows():
        for dx in args.dx:
            for name in args.cases:
                kind, h_over_dx = CASES[name]
                scene = jaxslosh.load_scene(CONFIG, {"numerics.dx": dx, "numerics.kernel": kind,
                                                     "numerics.h_over_dx": h_over_dx, **extra})
                for walls in args.walls:
                    for eps in args.eps:
                        yield dict(case=name, dx=dx, eps=eps, walls=walls,
                                   **({"set": args.set} if args.set else {}),
                                   **stiffness(scene, eps, walls))

    with float64():
        report(rows(), args.json)


if __name__ == "__main__":
    main()
