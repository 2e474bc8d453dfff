"""Tank motion and the body force it induces in the tank-fixed frame (paper eqs. 12-15).

The tank is rigid. A tank-fixed point r (x from the left wall, z from the bottom) is at

    X(t) = x_s(t) e_x + c + R(theta(t)) (r - c)

in the inertial frame, with x_s the surge displacement along the inertial +x axis (m), theta the
pitch angle, counter-clockwise positive (rad), c the tank-fixed rotation centre (m) and R the
rotation matrix. Newton's law in the tank frame then gives the body force per unit mass (m/s^2)

    F = R^T [(0, -g) - xdd_s e_x]              gravity and surge, rotated into the tank
        + thetadd (z', -x')                     Euler
        + thetad^2 (x', z')                     centrifugal
        + 2 thetad (w, -u)                      Coriolis (does no work: F_cor . v = 0)

with (x', z') = r - c and (u, w) the tank-frame velocity. For small theta and c at the origin
this is eqs. (14)-(15) with the Coriolis sign corrected (PHYSICS_NOTES s.1).

The motion derivatives are obtained by automatic differentiation of x_s(t) and theta(t),
never by hand. A scene without pitch has theta = 0 specialised away at trace time: the body
force is then uniform, (-xdd_s, -g).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from jaxslosh.scene import Pitch, Scene, Surge

__all__ = ["Harmonic", "Motion", "harmonic", "make_motion", "body_force", "ramp_factor"]


def _xp(t):
    """numpy for host arrays (scene validation and the time step start no JAX backend), else
    jax.numpy."""
    return np if isinstance(t, np.ndarray | float | int) else jnp


def ramp_factor(t, ramp: float):
    """Smooth ramp 0 -> 1 over ``ramp`` seconds: (1 - cos(pi t / ramp)) / 2; 1 if ramp = 0."""
    xp = _xp(t)
    if ramp <= 0.0:
        return xp.ones_like(t)
    s = xp.clip(t / ramp, 0.0, 1.0)
    return 0.5 * (1.0 - xp.cos(math.pi * s))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Harmonic:
    """One harmonic motion q(t) (surge in m, pitch in rad), a pytree whose amplitude, angular
    frequency and phase are traced arrays (so a batch of cases can vmap over them):

        start = "sine":  q(t) = ramp(t) A sin(omega t + phase)               (eqs. 12-13)
        start = "rest":  q(t) = ramp(t) A [cos(omega t + phase) - cos phase]

    ``start`` and ``ramp`` (s) are static: they change the traced program, not a value in it.
    """

    amplitude: jax.Array      # m (surge) or rad (pitch)
    frequency: jax.Array      # omega, rad/s
    phase: jax.Array          # rad
    start: str = field(default="sine", metadata=dict(static=True))
    ramp: float = field(default=0.0, metadata=dict(static=True))

    def __call__(self, t):
        xp = _xp(t)
        arg = self.frequency * t + self.phase
        if self.start == "sine":
            base = self.amplitude * xp.sin(arg)
        else:
            base = self.amplitude * (xp.cos(arg) - xp.cos(self.phase))
        return ramp_factor(t, self.ramp) * base


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Motion:
    """The rigid tank motion of one scene (a pytree; stack several to vmap over cases).

    ``surge(t)`` is x_s in m, ``pitch(t)`` is theta in rad (each a :class:`Harmonic`, or any
    callable of t); ``None`` where the scene has none, which specialises the body force at
    trace time. ``center`` is the tank-fixed rotation centre (m), ``gravity`` g (m/s^2).
    """

    surge: Callable | None
    pitch: Callable | None
    center: tuple[float, float] = field(metadata=dict(static=True))
    gravity: float = field(metadata=dict(static=True))

    def surge_kinematics(self, t):
        """(x_s, xd_s, xdd_s) at time t, by forward-mode autodiff of x_s(t)."""
        return _derivatives(self.surge, t)

    def pitch_kinematics(self, t):
        """(theta, thetad, thetadd) at time t, by forward-mode autodiff of theta(t)."""
        return _derivatives(self.pitch, t)


def _derivatives(q: Callable | None, t):
    if q is None:
        zero = jnp.zeros_like(t)
        return zero, zero, zero
    dq = lambda s: jax.jvp(q, (s,), (jnp.ones_like(s),))[1]  # noqa: E731
    value, velocity = jax.jvp(q, (t,), (jnp.ones_like(t),))
    _, acceleration = jax.jvp(dq, (t,), (jnp.ones_like(t),))
    return value, velocity, acceleration


def harmonic(scene: Scene, m: Surge | Pitch | None, dtype=None) -> Harmonic | None:
    """The :class:`Harmonic` of a [surge] or [pitch] table (frequency resolved, phase and
    pitch amplitude in radians); ``None`` without the table."""
    if m is None:
        return None
    amplitude = m.amplitude if isinstance(m, Surge) else math.radians(m.amplitude_deg)
    a = (lambda v: float(v)) if dtype is None else (lambda v: jnp.asarray(v, dtype))  # noqa: E731
    return Harmonic(amplitude=a(amplitude), frequency=a(scene.motion_frequency(m)),
                    phase=a(math.radians(m.phase_deg)), start=m.start, ramp=m.ramp)


def make_motion(scene: Scene, keep_zero: bool = False, dtype=None) -> Motion:
    """Build the :class:`Motion` of a scene. A motion of zero amplitude is dropped
    (specialised away) unless ``keep_zero``: a batch keeps it so that all its cases share one
    traced program."""

    def build(m: Surge | Pitch | None) -> Harmonic | None:
        if m is None:
            return None
        amplitude = m.amplitude if isinstance(m, Surge) else m.amplitude_deg
        if amplitude == 0.0 and not keep_zero:
            return None
        return harmonic(scene, m, dtype)

    return Motion(surge=build(scene.surge), pitch=build(scene.pitch), center=scene.pitch_center,
                  gravity=scene.fluid.gravity)


def body_force(motion: Motion, t, position, velocity=None):
    """Tank-frame body force per unit mass F (m/s^2) at ``position`` (..., 2) and time t (s).

    ``velocity`` (..., 2) enters only through the Coriolis term; pass ``None`` for points at
    rest in the tank frame (walls, sensors).
    """
    g = motion.gravity
    _, _, surge_acc = motion.surge_kinematics(t)
    if motion.pitch is None:
        # No rotation: F = (-xdd_s, -g), uniform in space.
        fx = -surge_acc * jnp.ones(position.shape[:-1], position.dtype)
        fz = -g * jnp.ones(position.shape[:-1], position.dtype)
        return jnp.stack([fx, fz], axis=-1)
    theta, rate, rate_dot = motion.pitch_kinematics(t)
    cos, sin = jnp.cos(theta), jnp.sin(theta)
    # R^T [(-xdd_s, -g)]: inertial gravity + surge reaction, rotated into the tank frame.
    ax_inertial, az_inertial = -surge_acc, -g
    fx = cos * ax_inertial + sin * az_inertial
    fz = -sin * ax_inertial + cos * az_inertial
    xr = position[..., 0] - motion.center[0]
    zr = position[..., 1] - motion.center[1]
    fx = fx + rate_dot * zr + rate**2 * xr          # Euler + centrifugal, eq. (14)
    fz = fz - rate_dot * xr + rate**2 * zr          # Euler + centrifugal, eq. (15)
    if velocity is not None:
        fx = fx + 2.0 * rate * velocity[..., 1]     # Coriolis, +2 thetad w
        fz = fz - 2.0 * rate * velocity[..., 0]     # Coriolis, -2 thetad u (corrected sign)
    return jnp.stack([fx, fz], axis=-1)


def max_frame_acceleration(motion: Motion, duration: float, extent: float) -> float:
    """Largest |F| (m/s^2) over [0, duration] for points within ``extent`` m of the rotation
    centre, sampled finely (for the force condition on dt): |xdd_s| + g + extent (|thetadd|
    + thetad^2), eqs. (14)-(15) bounded term by term.

    Evaluated on the host in float64 numpy (so that validating a scene starts no JAX
    backend): the motion's derivatives by central differences of step 1e-4 s, whose error
    (~1e-8 of the amplitude omega^2 for omega < 10 rad/s) is immaterial for a bound. The body
    force of the simulation itself differentiates the motion exactly (autodiff)."""
    n = max(2000, int(200 * duration))
    t = np.linspace(0.0, duration, n)
    step = 1e-4

    def rates(q):
        if q is None:
            return np.zeros_like(t), np.zeros_like(t)
        before, now, after = (np.asarray(q(t + s), float) for s in (-step, 0.0, step))
        return (after - before) / (2 * step), (after - 2 * now + before) / step**2

    _, surge_acc = rates(motion.surge)
    rate, rate_dot = rates(motion.pitch)
    a = np.abs(surge_acc) + motion.gravity + extent * (np.abs(rate_dot) + rate**2)
    return float(np.max(a))
