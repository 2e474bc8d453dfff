"""The health rules of a running SPH case: what makes the host stop it, with which message.

A case is stopped at the first output sample where

- any position, velocity or density is non-finite (the run blew up);
- a particle has left the computational domain through a wall, the bottom or a ceiling (it
  has escaped the tank). Spray thrown above an open tank is not stopped for: it flies under
  the body force alone and falls back in (the neighbour lists stay complete outside the
  domain, :mod:`jaxslosh.sph.neighbors`);
- the density error max |rho / rho0 - 1| of the liquid exceeds :data:`MAX_DENSITY_ERROR`
  (weak compressibility lost). Spray (with numerics.spray_ambient: particles whose kernel
  support is too sparse to renormalise, :func:`jaxslosh.sph.forces.sparse_support`) is not
  counted: its continuity density is a truncated kernel sum, not the liquid's compression,
  and droplets meeting at a few m/s compress it by 10-25 % (measured on SPHERIC Test 10 at
  dx = 0.006, where the liquid's own error stayed under 1.5 %);
- a particle moves faster than :data:`MAX_MACH` c0 (weak compressibility lost);
- the effective CFL number dt (c0 + max |v|) / h, or the force number dt sqrt(max |a| / h),
  exceeds the measured stability edge :data:`jaxslosh.sph.timestep.STABLE_CFL` of the
  kick-drift-kick step. The time step is fixed for a run and chosen from c0 + sqrt(g d) and
  the frame acceleration (:mod:`jaxslosh.sph.timestep`); these two checks are where the flow
  the run actually met is held to the same edge.

and a neighbour list that must grow beyond :data:`MAX_NEIGHBOR_GROWTH` times its first
capacity stops the case too (clumping or blow-up). Every message starts
``step N, t = T s:`` and ends with what to change; the error's ``cause`` names the rule
(:data:`CAUSES`). A single run stopped on :data:`WEAK_COMPRESSIBILITY` goes on from its last
checkpoint with a doubled sound speed (:func:`raised_sound_speed`, run.sound_speed_raises,
:mod:`jaxslosh.studies.run`).
"""

from __future__ import annotations

import math

import numpy as np

from jaxslosh.errors import JaxsloshError
from jaxslosh.sph.timestep import STABLE_CFL

__all__ = ["SimulationError", "MAX_DENSITY_ERROR", "MAX_MACH", "MAX_NEIGHBOR_GROWTH",
           "WEAK_COMPRESSIBILITY", "CAUSES", "health_failure", "clumping_message",
           "grown_capacity", "raised_sound_speed"]

MAX_DENSITY_ERROR = 0.2   # |rho/rho0 - 1| above this is a blown-up weakly-compressible run
MAX_MACH = 0.5            # |v| / c0 above this: the flow is no longer weakly compressible
# A weakly-compressible flow (density within 20 %) never needs much more than the still
# lattice's neighbour slots; a list that must grow beyond this factor of its first capacity
# means particles are clumping (tensile instability) or the run blew up (NaN positions fill
# single cells): stop instead of growing without bound.
MAX_NEIGHBOR_GROWTH = 2.5



# The causes a health stop names (SimulationError.cause): the two that a higher sound speed
# remedies are WEAK_COMPRESSIBILITY (a run stopped on them goes on from its last checkpoint
# with one, run.sound_speed_raises: jaxslosh.studies.run).
WEAK_COMPRESSIBILITY = ("density_error", "mach")
CAUSES = ("blow_up", "left_domain", *WEAK_COMPRESSIBILITY, "cfl", "force", "clumping")


class SimulationError(JaxsloshError, RuntimeError):
    """A run that went bad; the message says the step, the time and the cause, and where to
    go on from. ``cause`` is one of :data:`CAUSES` where the health rules named it (None
    otherwise); ``stop`` the step, time and cause alone."""

    def __init__(self, message: str, cause: str | None = None, stop: str | None = None):
        super().__init__(message)
        self.cause = cause
        self.stop = stop or message   # the health rule's message alone (no remedies)


def raised_sound_speed(c0: float) -> float:
    """The sound speed (m/s) a run stopped on weak compressibility goes on with: twice ``c0``,
    to three significant digits (the value the stop message names)."""
    return float(f"{2.0 * c0:.3g}")


def health_failure(health: dict, times: np.ndarray, steps: np.ndarray
                   ) -> tuple[int, str, str] | None:
    """(index of the first bad sample, message, cause) of one case's health rows, or None;
    the cause is one of :data:`CAUSES`. ``health`` maps the names of
    :data:`jaxslosh.output.results.HEALTH_SERIES` (and ``left_domain``) to (n,) rows."""
    for i in range(len(times)):
        cause = code = None
        if not bool(health["finite"][i]):
            cause, code = "non-finite position, velocity or density (the run blew up)", "blow_up"
        elif health["left_domain"][i] > 0:
            code = "left_domain"
            cause = (f"{int(health['left_domain'][i])} particles left the computational "
                     "domain (escaped through a wall, the bottom or the ceiling)")
        elif health["max_density_error"][i] > MAX_DENSITY_ERROR:
            code = "density_error"
            cause = (f"density error {health['max_density_error'][i]:.1%} exceeds "
                     f"{MAX_DENSITY_ERROR:.0%} (weak compressibility lost: raise "
                     "numerics.sound_speed (or lower numerics.mach) or lower numerics.cfl)")
        elif health["max_mach"][i] > MAX_MACH:
            code = "mach"
            cause = (f"a particle moves at {health['max_mach'][i]:.2f} c0 "
                     f"({health['max_speed'][i]:.3g} m/s), above {MAX_MACH} c0 (weak "
                     "compressibility lost: raise numerics.sound_speed or lower numerics.mach)")
        elif health["cfl_number"][i] > STABLE_CFL:
            code = "cfl"
            cause = (f"the effective CFL number dt (c0 + max|v|) / h = "
                     f"{health['cfl_number'][i]:.3f} exceeds the stability edge {STABLE_CFL} "
                     f"(max |v| = {health['max_speed'][i]:.3g} m/s: lower numerics.cfl or "
                     "numerics.dt)")
        elif health["force_number"][i] > STABLE_CFL:
            code = "force"
            cause = (f"the force number dt sqrt(max|a| / h) = {health['force_number'][i]:.3f} "
                     f"exceeds the stability edge {STABLE_CFL} (max |a| = "
                     f"{health['max_acceleration'][i]:.3g} m/s^2: lower numerics.cfl or "
                     "numerics.dt)")
        if cause:
            return i, f"step {int(steps[i])}, t = {times[i]:.4f} s: {cause}", code
    return None


def clumping_message(base_capacity: int, capacity: int, step0: int, dt: float,
                     step1: int) -> str:
    """The failure message of a neighbour list of ``capacity`` slots that would outgrow
    :data:`MAX_NEIGHBOR_GROWTH` times its first ``base_capacity``."""
    return (f"step {step0}, t = {step0 * dt:.4f} s (in the chunk to t = {step1 * dt:.4f} s): "
            f"the neighbour list needs more than {capacity} slots per particle, "
            f"over {MAX_NEIGHBOR_GROWTH:g}x its first {base_capacity}: particles are clumping "
            "(tensile instability) or the run blew up (lower numerics.cfl, raise "
            "numerics.alpha or numerics.sound_speed)")


def grown_capacity(capacity: int) -> int:
    """Slots per particle after an overflow: 20 % more than the list that overflowed (the list
    starts at 1.1 x the occupancy of the still lattice; every slot costs force work at every
    step, so the growth is kept small)."""
    return int(math.ceil(capacity * 1.2))
