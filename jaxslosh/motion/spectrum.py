"""Irregular tank motion from a sea-state spectrum: a random-phase sum.

JONSWAP spectral shape in angular frequency omega (rad/s), peak omega_p = 2 pi / T_p:

    S(omega) = C omega^-5 exp(-5/4 (omega_p / omega)^4) gamma^r,
    r = exp(-(omega - omega_p)^2 / (2 sigma^2 omega_p^2)),  sigma = 0.07 (omega <= omega_p),
                                                             0.09 (omega > omega_p)

(gamma = 1 is the Pierson-Moskowitz shape). The motion is the random-phase sum

    q(t) = ramp(t) sum_k a_k cos(omega_k t + phi_k),    a_k = sqrt(2 S(omega_k) d_omega)

over K components at the mid-points omega_k of K equal bins spanning ``band`` x omega_p, with
phases phi_k uniform in [0, 2 pi) drawn from numpy's PCG64 generator seeded by ``seed``
(reproducible across machines). C is set so that the realised variance sum_k a_k^2 / 2 is the
spectrum's m0 = (A_s / 2)^2 for the significant amplitude A_s = 2 sqrt(m0) (half the
significant height 4 sqrt(m0)). The sum repeats after 2 pi / d_omega: runs longer than that
see the same record again (``jaxslosh check`` reports it). ramp (s) starts the tank from rest
(:func:`jaxslosh.motion.harmonic.ramp_factor`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from jaxslosh.motion.harmonic import array_module, ramp_bounds, ramp_factor

__all__ = ["Irregular", "irregular", "spectral_density", "components"]


def spectral_density(omega, peak_frequency: float, gamma: float):
    """The JONSWAP shape (module docstring) with C = 1, at omega (rad/s)."""
    omega = np.asarray(omega, float)
    sigma = np.where(omega <= peak_frequency, 0.07, 0.09)
    r = np.exp(-((omega - peak_frequency) ** 2) / (2 * sigma**2 * peak_frequency**2))
    return omega**-5.0 * np.exp(-1.25 * (peak_frequency / omega) ** 4) * gamma**r


def components(significant_amplitude: float, peak_frequency: float, gamma: float, count: int,
               band: tuple[float, float], seed: int):
    """(a_k, omega_k, phi_k, d_omega) of the random-phase sum (module docstring)."""
    lo, hi = band[0] * peak_frequency, band[1] * peak_frequency
    d_omega = (hi - lo) / count
    omega = lo + (np.arange(count) + 0.5) * d_omega
    shape = spectral_density(omega, peak_frequency, gamma)
    m0 = (significant_amplitude / 2.0) ** 2
    amplitude = np.sqrt(2.0 * shape * d_omega)
    amplitude *= math.sqrt(m0 / (0.5 * np.sum(amplitude**2)))
    phase = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi, count)
    return amplitude, omega, phase, d_omega


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Irregular:
    """A random-phase sum (module docstring): amplitudes a_k (m or rad), frequencies omega_k
    (rad/s) and phases phi_k (rad), each (K,), traced; the ramp (s) is static."""

    amplitude: jax.Array
    frequency: jax.Array
    phase: jax.Array
    ramp: float = field(default=0.0, metadata=dict(static=True))

    def __call__(self, t):
        xp = array_module(t)
        arg = self.frequency * xp.asarray(t)[..., None] + self.phase
        return ramp_factor(t, self.ramp) * xp.sum(self.amplitude * xp.cos(arg), axis=-1)

    def rate_bounds(self) -> tuple[float, float]:
        """Upper bounds of |q'| and |q''| over all t (independent of the phases, so every
        seed of an ensemble gets the same time step): with R = ramp and s the sum,
        |q'| <= |R'| sum a + sum a omega, |q''| <= |R''| sum a + 2 |R'| sum a omega
        + sum a omega^2."""
        a, w = np.abs(np.asarray(self.amplitude)), np.asarray(self.frequency)
        r1, r2 = ramp_bounds(self.ramp)
        s0, s1, s2 = float(np.sum(a)), float(np.sum(a * w)), float(np.sum(a * w**2))
        return r1 * s0 + s1, r2 * s0 + 2 * r1 * s1 + s2

    @property
    def jump_times(self) -> tuple[float, ...]:
        return (self.ramp,) if self.ramp > 0 else ()


def irregular(significant_amplitude: float, peak_frequency: float, gamma: float, count: int,
              band: tuple[float, float], seed: int, ramp: float, dtype=None) -> Irregular:
    """The :class:`Irregular` motion of a spectrum (float64 numpy leaves for ``dtype=None``)."""
    a, w, phi, _ = components(significant_amplitude, peak_frequency, gamma, count, band, seed)
    arr = (lambda v: v) if dtype is None else (lambda v: jnp.asarray(v, dtype))  # noqa: E731
    return Irregular(amplitude=arr(a), frequency=arr(w), phase=arr(phi), ramp=ramp)
