"""A hand-written numba version of jaxslosh's SPH step, for side-by-side throughput (issue 8).

The same per-step work as :meth:`jaxslosh.sph.integrate.SPHSystem.step` on a surge-only scene:
kick, drift, a cell list rebuilt at every step (counting sort into cells of size 3h), the
continuity pass (eq. 7) over the fluid particles, the density drift, the wall-pressure
sensor pass (eq. 17) over the wall particles, the momentum pass (eqs. 8-9) over the fluid
particles with the tank-frame body force, and the last kick. Float32 arrays like the default
scene, ``parallel=True`` loops over rows (numba's threads use every core), each pair visited
from both sides (no scatter), so the work is that of jaxslosh's full lists.

It reads everything (particles, masses, walls, dt, the surge acceleration at every step) from a
jaxslosh system, so both codes run the very same scene; :func:`check_rates` compares their
rates at one state (float32 round-off). Used by benchmarks/throughput.py:

    python benchmarks/throughput.py --dx 0.02 0.01          # jaxslosh and numba, side by side
"""

from __future__ import annotations

import math
import time

import numba
import numpy as np

GAMMA = 7.0
SUPPORT = 3.0
_TAIL = math.exp(-SUPPORT**2)
# the C1-truncated Gaussian of jaxslosh.sph.kernels
_NORM = 1.0 / (math.pi * (1.0 - _TAIL * (1.0 + (1.0 + SUPPORT**2) * SUPPORT**2
                                        - 0.5 * SUPPORT**4)))
F32_HALF = np.float32(0.5)


@numba.njit(cache=True)
def _cell_list(px, pz, x0, z0, cell, ncx, ncz):
    """Counting sort of particles into cells: (start (ncells + 1), order (N))."""
    n = px.shape[0]
    cid = np.empty(n, np.int64)
    count = np.zeros(ncx * ncz + 1, np.int64)
    for i in range(n):
        cx = min(max(int((px[i] - x0) / cell), 0), ncx - 1)
        cz = min(max(int((pz[i] - z0) / cell), 0), ncz - 1)
        cid[i] = cz * ncx + cx
        count[cid[i] + 1] += 1
    for c in range(ncx * ncz):
        count[c + 1] += count[c]
    fill = count[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        order[fill[cid[i]]] = i
        fill[cid[i]] += 1
    return count, order


@numba.njit(parallel=True, fastmath=True, cache=True)
def _continuity(px, pz, vx, vz, nf, mass, rho, wall_volume, start, order,
                x0, z0, cell, ncx, ncz, h, drho):
    r2max = (SUPPORT * h) ** 2
    gfac = -2.0 * _NORM / h**4
    for i in numba.prange(nf):
        cx = min(max(int((px[i] - x0) / cell), 0), ncx - 1)
        cz = min(max(int((pz[i] - z0) / cell), 0), ncz - 1)
        acc = 0.0
        for dz in range(-1, 2):
            z = cz + dz
            if z < 0 or z >= ncz:
                continue
            for dxc in range(-1, 2):
                x = cx + dxc
                if x < 0 or x >= ncx:
                    continue
                c = z * ncx + x
                for k in range(start[c], start[c + 1]):
                    j = order[k]
                    if j == i:
                        continue
                    rx, rz = px[i] - px[j], pz[i] - pz[j]
                    r2 = rx * rx + rz * rz
                    if r2 >= r2max:
                        continue
                    f = gfac * (math.exp(-r2 / (h * h)) - _TAIL)
                    m = mass[j] if j < nf else rho[i] * wall_volume
                    acc += m * f * ((vx[i] - vx[j]) * rx + (vz[i] - vz[j]) * rz)
        drho[i] = acc


@numba.njit(parallel=True, fastmath=True, cache=True)
def _wall_pressure(px, pz, nf, rho, p, fx, fz, start, order, x0, z0, cell, ncx, ncz, h, pw):
    r2max = (SUPPORT * h) ** 2
    nw = px.shape[0] - nf
    for b in numba.prange(nw):
        i = nf + b
        cx = min(max(int((px[i] - x0) / cell), 0), ncx - 1)
        cz = min(max(int((pz[i] - z0) / cell), 0), ncz - 1)
        wsum = 0.0
        psum = 0.0
        for dz in range(-1, 2):
            z = cz + dz
            if z < 0 or z >= ncz:
                continue
            for dxc in range(-1, 2):
                x = cx + dxc
                if x < 0 or x >= ncx:
                    continue
                c = z * ncx + x
                for k in range(start[c], start[c + 1]):
                    j = order[k]
                    if j >= nf:
                        continue
                    rx, rz = px[i] - px[j], pz[i] - pz[j]
                    r2 = rx * rx + rz * rz
                    if r2 >= r2max:
                        continue
                    w = math.exp(-r2 / (h * h)) - _TAIL * (1.0 + SUPPORT**2 - r2 / (h * h))
                    wsum += w
                    psum += w * (p[j] + rho[j] * (fx * rx + fz * rz))
        pw[b] = max(psum / wsum, 0.0) if wsum > 0.0 else 0.0


@numba.njit(parallel=True, fastmath=True, cache=True)
def _momentum(px, pz, vx, vz, nf, mass_all, rho_all, p_all, c_all, start, order, x0, z0,
              cell, ncx, ncz, h, alpha, beta, wall_visc, fx, fz, ax, az):
    r2max = (SUPPORT * h) ** 2
    gfac = -2.0 * _NORM / h**4
    for i in numba.prange(nf):
        cx = min(max(int((px[i] - x0) / cell), 0), ncx - 1)
        cz = min(max(int((pz[i] - z0) / cell), 0), ncz - 1)
        ci = c_all[i]
        pi_term = p_all[i] / (rho_all[i] * rho_all[i])
        sx = 0.0
        sz = 0.0
        for dz in range(-1, 2):
            z = cz + dz
            if z < 0 or z >= ncz:
                continue
            for dxc in range(-1, 2):
                x = cx + dxc
                if x < 0 or x >= ncx:
                    continue
                c = z * ncx + x
                for k in range(start[c], start[c + 1]):
                    j = order[k]
                    if j == i:
                        continue
                    rx, rz = px[i] - px[j], pz[i] - pz[j]
                    r2 = rx * rx + rz * rz
                    if r2 >= r2max:
                        continue
                    f = gfac * (math.exp(-r2 / (h * h)) - _TAIL)
                    vdr = (vx[i] - vx[j]) * rx + (vz[i] - vz[j]) * rz
                    visc = 0.0
                    if vdr < 0.0:
                        mu = h * vdr / (r2 + 0.01 * h * h)
                        visc = (-alpha * 0.5 * (ci + c_all[j]) * mu + beta * mu * mu) / (
                            0.5 * (rho_all[i] + rho_all[j]))
                        if j >= nf:          # numerics.wall_viscosity on wall pairs
                            visc *= wall_visc
                    coeff = mass_all[j] * (pi_term + p_all[j] / (rho_all[j] * rho_all[j])
                                           + visc) * f
                    sx += coeff * rx
                    sz += coeff * rz
        ax[i] = -sx + fx
        az[i] = -sz + fz


class NumbaSPH:
    """The numba step on the scene of a jaxslosh ``SPHSystem`` (surge only, no Balsara)."""

    def __init__(self, system):
        if system.motion.pitch is not None or system.params.balsara:
            raise ValueError("reference_numba covers surge-only scenes without Balsara")
        f32 = np.float32
        self.nf, self.nw = system.n_fluid, system.n_wall
        self.dt = f32(system.dt)
        self.mass = np.asarray(system.fluid_mass, f32)
        self.wall = np.asarray(system.wall_position, f32)
        self.wall_volume = f32(system.wall_volume)
        prm = system.params
        self.h, self.rho0, self.c0 = f32(prm.h), f32(prm.rho0), f32(prm.c0)
        self.alpha, self.beta = f32(prm.alpha), f32(prm.beta)
        self.wall_visc = f32(prm.wall_viscosity)
        self.g = f32(system.motion.gravity)
        self.tait_b = self.rho0 * self.c0**2 / f32(GAMMA)
        lower = -np.asarray(system.neighbors.offset, float)
        self.x0, self.z0 = f32(lower[0]), f32(lower[1])
        self.cell = f32(SUPPORT * float(prm.h))
        box = np.asarray(system.neighbors.box, float)
        self.ncx = int(box[0] // self.cell) + 1
        self.ncz = int(box[1] // self.cell) + 1
        self.system = system

    def surge_accelerations(self, steps: int, first: int = 0) -> np.ndarray:
        """xdd_s (m/s^2) at the step times first .. first + steps, from jaxslosh's motion."""
        import jax.numpy as jnp

        sys = self.system
        t = jnp.arange(first, first + steps + 1) * sys.dt
        return np.asarray(sys.motion.surge_kinematics(t)[2], np.float32)

    def rates(self, pos, vel, rho, surge_acc):
        """(drho/dt, acceleration) at a state: eq. (7), then (17) and (8)-(9) with the
        density already at this state (the second half of the step)."""
        f32 = np.float32
        px = np.concatenate([pos[:, 0], self.wall[:, 0]]).astype(f32)
        pz = np.concatenate([pos[:, 1], self.wall[:, 1]]).astype(f32)
        vx = np.concatenate([vel[:, 0], np.zeros(self.nw, f32)]).astype(f32)
        vz = np.concatenate([vel[:, 1], np.zeros(self.nw, f32)]).astype(f32)
        start, order = _cell_list(px, pz, self.x0, self.z0, self.cell, self.ncx, self.ncz)
        drho = np.empty(self.nf, f32)
        _continuity(px, pz, vx, vz, self.nf, self.mass, rho, self.wall_volume, start, order,
                    self.x0, self.z0, self.cell, self.ncx, self.ncz, self.h, drho)
        return drho, self._acceleration(px, pz, vx, vz, rho, start, order, surge_acc)

    def _acceleration(self, px, pz, vx, vz, rho, start, order, surge_acc):
        f32 = np.float32
        fx, fz = f32(-surge_acc), f32(-self.g)
        p = (self.tait_b * ((rho / self.rho0) ** f32(GAMMA) - f32(1))).astype(f32)
        pw = np.empty(self.nw, f32)
        _wall_pressure(px, pz, self.nf, rho, p, fx, fz, start, order, self.x0, self.z0,
                       self.cell, self.ncx, self.ncz, self.h, pw)
        rho_w = (self.rho0 * np.maximum(f32(1) + pw / self.tait_b, f32(1e-6))
                 ** f32(1 / GAMMA)).astype(f32)
        rho_all = np.concatenate([rho, rho_w])
        p_all = np.concatenate([p, pw])
        m_all = np.concatenate([self.mass, rho_w * self.wall_volume]).astype(f32)
        c_all = (self.c0 * (rho_all / self.rho0) ** f32(0.5 * (GAMMA - 1.0))).astype(f32)
        ax = np.empty(self.nf, f32)
        az = np.empty(self.nf, f32)
        _momentum(px, pz, vx, vz, self.nf, m_all, rho_all, p_all, c_all, start, order,
                  self.x0, self.z0, self.cell, self.ncx, self.ncz, self.h, self.alpha,
                  self.beta, self.wall_visc, fx, fz, ax, az)
        return np.stack([ax, az], axis=1)

    def run(self, pos, vel, rho, acc, steps: int, first: int = 0):
        """Advance ``steps`` kick-drift-kick steps from step number ``first``; returns the state
        (pos, vel, rho, acc) and the wall time (s) of the loop."""
        surge = self.surge_accelerations(steps, first)
        dt = self.dt
        pos, vel, rho, acc = (np.array(a, np.float32) for a in (pos, vel, rho, acc))
        t0 = time.perf_counter()
        for n in range(steps):
            v_half = vel + F32_HALF * dt * acc                         # kick
            pos = pos + dt * v_half                                    # drift
            px = np.concatenate([pos[:, 0], self.wall[:, 0]])
            pz = np.concatenate([pos[:, 1], self.wall[:, 1]])
            vx = np.concatenate([v_half[:, 0], np.zeros(self.nw, np.float32)])
            vz = np.concatenate([v_half[:, 1], np.zeros(self.nw, np.float32)])
            start, order = _cell_list(px, pz, self.x0, self.z0, self.cell, self.ncx,
                                      self.ncz)                        # rebuilt every step
            drho = np.empty(self.nf, np.float32)
            _continuity(px, pz, vx, vz, self.nf, self.mass, rho, self.wall_volume, start,
                        order, self.x0, self.z0, self.cell, self.ncx, self.ncz, self.h, drho)
            rho = rho + dt * drho                                      # density drift (7)
            acc = self._acceleration(px, pz, vx, vz, rho, start, order, surge[n + 1])
            vel = v_half + F32_HALF * dt * acc                         # kick
        return (pos, vel, rho, acc), time.perf_counter() - t0


def check_rates(system, state) -> dict:
    """Largest relative difference between jaxslosh's and numba's rates at ``state`` (after a
    step, so that the neighbour list and the density are those of the state)."""
    import jax

    ref = NumbaSPH(system)
    nbrs = system.neighbors.allocate(system.all_positions(state.position))
    drho = system.density_rate(system.params, state.position, state.velocity, state.density,
                               nbrs.idx)
    acc = system.acceleration(system.params, state.position, state.velocity, state.density,
                              state.step, nbrs.idx)
    s = jax.device_get(state)
    n_drho, n_acc = ref.rates(np.asarray(s.position), np.asarray(s.velocity),
                              np.asarray(s.density, np.float32),
                              float(ref.surge_accelerations(0, int(s.step))[0]))
    scale_d = float(np.max(np.abs(drho)))
    scale_a = float(np.max(np.abs(acc)))
    return dict(density_rate=float(np.max(np.abs(n_drho - np.asarray(drho)))) / scale_d,
                acceleration=float(np.max(np.abs(n_acc - np.asarray(acc)))) / scale_a)
