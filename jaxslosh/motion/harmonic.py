"""Harmonic tank motion (paper eqs. 12-13) and the smooth ramp that starts any motion.

    start = "sine":  q(t) = ramp(t) A sin(omega t + phase)
    start = "rest":  q(t) = ramp(t) A [cos(omega t + phase) - cos phase]
    ramp(t) = (1 - cos(pi t / T_r)) / 2 for t < T_r, 1 after (1 for T_r = 0)

q is a surge or heave displacement (m) or a pitch angle (rad). Derivatives are taken by
automatic differentiation (:mod:`jaxslosh.motion.frame`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["Harmonic", "harmonic", "ramp_factor", "array_module"]


def array_module(t):
    """numpy for host values (scene validation and the time step start no JAX backend), else
    jax.numpy."""
    return np if isinstance(t, np.ndarray | float | int) else jnp


def ramp_factor(t, ramp: float):
    """Smooth ramp 0 -> 1 over ``ramp`` seconds: (1 - cos(pi t / ramp)) / 2; 1 if ramp = 0."""
    xp = array_module(t)
    if ramp <= 0.0:
        return xp.ones_like(t)
    s = xp.clip(t / ramp, 0.0, 1.0)
    return 0.5 * (1.0 - xp.cos(math.pi * s))


def ramp_bounds(ramp: float) -> tuple[float, float]:
    """max |ramp'| (1/s) and max |ramp''| (1/s^2) of :func:`ramp_factor`."""
    if ramp <= 0.0:
        return 0.0, 0.0
    return math.pi / (2 * ramp), math.pi**2 / (2 * ramp**2)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Harmonic:
    """One harmonic motion q(t) (surge or heave in m, pitch in rad), a pytree whose amplitude,
    angular frequency and phase are traced arrays (so a batch of cases can vmap over them);
    ``start`` and ``ramp`` (s) are static: they change the traced program, not a value in it.
    See the module docstring for q(t).
    """

    amplitude: jax.Array      # m (surge, heave) or rad (pitch)
    frequency: jax.Array      # omega, rad/s
    phase: jax.Array          # rad
    start: str = field(default="sine", metadata=dict(static=True))
    ramp: float = field(default=0.0, metadata=dict(static=True))

    def __call__(self, t):
        xp = array_module(t)
        arg = self.frequency * t + self.phase
        if self.start == "sine":
            base = self.amplitude * xp.sin(arg)
        else:
            base = self.amplitude * (xp.cos(arg) - xp.cos(self.phase))
        return ramp_factor(t, self.ramp) * base

    @property
    def jump_times(self) -> tuple[float, ...]:
        """Times (s) where q'' is discontinuous (the end of the ramp)."""
        return (self.ramp,) if self.ramp > 0 else ()


def harmonic(amplitude: float, frequency: float, phase: float, start: str, ramp: float,
             dtype=None) -> Harmonic:
    """A :class:`Harmonic` with float leaves (``dtype=None``) or JAX arrays of ``dtype``."""
    a = (lambda v: float(v)) if dtype is None else (lambda v: jnp.asarray(v, dtype))  # noqa: E731
    return Harmonic(amplitude=a(amplitude), frequency=a(frequency), phase=a(phase),
                    start=start, ramp=ramp)
