"""Potential flow on the particle lattice: Laplace's equation with a prescribed normal velocity
on the tank walls and Phi = 0 on the free surface.

    lap Phi = 0 in the liquid,  dPhi/dn = U(r) . n on x = 0, x = l and z = 0,  Phi = 0 on top

discretised by finite volumes on the cells ((i + 1/2) sx, (k + 1/2) sz) of the particle
lattice (the cell centres are the particles' initial positions) and solved with a sparse
direct solver. Used for the impulsive start of a run (:mod:`jaxslosh.sph.particles`) and for the
rotation potential of the modal pitch pressure (:mod:`jaxslosh.modal`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["solve_wall_potential"]

_FACES = ((1, 0), (-1, 0), (0, 1), (0, -1))


def solve_wall_potential(cells: np.ndarray, spacing: tuple[float, float], nx: int,
                         wall_velocity: Callable) -> tuple[np.ndarray, np.ndarray]:
    """(Phi (Nc,), grad Phi (Nc, 2)) at the centres of the liquid ``cells`` (Nc, 2) = (i, k).

    ``wall_velocity(x, z) -> (ux, uz)`` is the velocity of the wall (m/s) at a face centre; the
    liquid cells span columns 0..nx-1 with the bottom at k = 0; a face to an empty cell above
    is free surface. Phi in m^2/s, grad Phi in m/s.
    """
    sx, sz = spacing
    n = len(cells)
    i, k = cells[:, 0], cells[:, 1]
    index = -np.ones(cells.max(axis=0) + 2, dtype=np.int64)
    index[i, k] = np.arange(n)
    x, z = (i + 0.5) * sx, (k + 0.5) * sz

    def face(di, dk):
        ni, nk = i + di, k + dk
        wall = (ni < 0) | (ni >= nx) | (nk < 0)
        nbr = np.where(wall, -1, index[np.clip(ni, 0, None), np.clip(nk, 0, None)])
        length, dist = (sz, sx) if di else (sx, sz)
        u = wall_velocity(x + 0.5 * di * sx, z + 0.5 * dk * sz)
        normal_u = u[0] * di + u[1] * dk
        return wall, nbr, length, dist, normal_u

    rows, cols, vals = [], [], []
    diag = np.zeros(n)
    rhs = np.zeros(n)
    for di, dk in _FACES:
        wall, nbr, length, dist, normal_u = face(di, dk)
        interior = ~wall & (nbr >= 0)
        surface = ~wall & (nbr < 0)
        rhs -= np.where(wall, normal_u * length, 0.0)      # prescribed outward flux
        diag -= np.where(interior, length / dist, 0.0) + np.where(surface, 2 * length / dist, 0.0)
        rows.append(np.nonzero(interior)[0])
        cols.append(nbr[interior])
        vals.append(np.full(interior.sum(), length / dist))
    rows.append(np.arange(n))
    cols.append(np.arange(n))
    vals.append(diag)
    a = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n))
    phi = spla.spsolve(a, rhs)
    # Cell-centred gradient: the mean of the two face gradients along each axis.
    grad = np.zeros((n, 2))
    for axis, (di, dk) in enumerate(((1, 0), (0, 1))):
        sides = []
        for sgn in (1, -1):
            wall, nbr, _, dist, _ = face(sgn * di, sgn * dk)
            u = wall_velocity(x + 0.5 * sgn * di * sx, z + 0.5 * sgn * dk * sz)[axis]
            g = np.where(wall, u * np.ones(n), 0.0)
            g = np.where(~wall & (nbr >= 0), sgn * (phi[np.maximum(nbr, 0)] - phi) / dist, g)
            g = np.where(~wall & (nbr < 0), sgn * (0.0 - phi) / (0.5 * dist), g)
            sides.append(g)
        grad[:, axis] = 0.5 * (sides[0] + sides[1])
    return phi, grad
