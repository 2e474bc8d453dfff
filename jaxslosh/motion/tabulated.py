"""Tank motion from a sampled record: a twice-differentiable interpolant, as a pytree.

A record gives samples q_k = q(t_k) of one degree of freedom (surge or heave in m, pitch in
rad) and optionally its rate and acceleration columns. The frame forces need q, q' and q''
at any t (:mod:`jaxslosh.motion.frame`):

- **value**: the not-a-knot cubic spline S through (t_k, q_k) (scipy's ``CubicSpline``): C2,
  so S'' is continuous (piecewise linear) and the frame force has no jumps;
- **rate**: the record's rate column through its own cubic spline where given, else S';
- **acceleration**: the record's acceleration column where given, else the derivative of the
  rate (S'' without a rate column).

Differentiating samples twice amplifies their noise by (omega dt)^-2; ``cutoff`` (Hz) > 0
first low-passes the columns that will be differentiated with a zero-phase 4th-order
Butterworth filter (scipy's ``sosfiltfilt``), for measured records without rate columns.
Without it the interpolant passes every frequency up to the record's Nyquist frequency
1 / (2 dt). The interpolation error of a smooth q is O(dt^4 q'''') in value and O(dt^2 q'''')
in acceleration: for a sine of frequency omega sampled every dt, about (omega dt)^2 / 12 of
its acceleration amplitude away from the ends (measured in tests/test_motion_records.py).

The motion is q(t) = scale * S(t + time_shift): ``time_shift`` (s) is the record time at the
run's t = 0. ``scale`` and ``time_shift`` are traced leaves, as are the spline coefficients
(linear in the samples), so a misfit can be differentiated with respect to each.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jaxslosh.motion.harmonic import array_module

__all__ = ["Tabulated", "spline_coefficients", "is_uniform", "lowpass", "tabulated"]


def spline_coefficients(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(K - 1, 4) coefficients c of the not-a-knot cubic spline through (t_k, q_k): on
    [t_k, t_k+1], S = c0 + c1 u + c2 u^2 + c3 u^3 with u = t - t_k."""
    from scipy.interpolate import CubicSpline

    if len(t) < 4:
        # not-a-knot needs 4 points; fewer get the natural spline's linear/quadratic fit
        spline = CubicSpline(t, q, bc_type="natural")
    else:
        spline = CubicSpline(t, q, bc_type="not-a-knot")
    return np.ascontiguousarray(spline.c[::-1].T)


UNIFORM_TOLERANCE = 0.01   # largest relative deviation of a step from the mean step


def is_uniform(t: np.ndarray) -> bool:
    """Whether the sample times are uniform within :data:`UNIFORM_TOLERANCE` (what the
    low-pass filter needs)."""
    dt = np.diff(t)
    return bool(np.max(np.abs(dt / np.mean(dt) - 1.0)) <= UNIFORM_TOLERANCE)


def lowpass(t: np.ndarray, q: np.ndarray, cutoff: float) -> np.ndarray:
    """q low-passed at ``cutoff`` Hz by a zero-phase 4th-order Butterworth filter; the
    samples must be uniform in time (:func:`is_uniform`)."""
    from scipy.signal import butter, sosfiltfilt

    if not is_uniform(t):
        raise ValueError("a cutoff needs uniformly sampled times (within 1 %)")
    dt = np.diff(t)
    nyquist = 0.5 / np.mean(dt)
    if cutoff >= nyquist:
        return q
    sos = butter(4, cutoff / nyquist, output="sos")
    return sosfiltfilt(sos, q)


def _piecewise(knots, coefficients, s):
    """(S, S', S'') of the piecewise cubic at s (any shape)."""
    xp = array_module(s)
    knots, coefficients = xp.asarray(knots), xp.asarray(coefficients)
    i = xp.clip(xp.searchsorted(knots, s, side="right") - 1, 0, knots.shape[0] - 2)
    u = s - knots[i]
    c = coefficients[i]
    c0, c1, c2, c3 = c[..., 0], c[..., 1], c[..., 2], c[..., 3]
    value = c0 + u * (c1 + u * (c2 + u * c3))
    rate = c1 + u * (2.0 * c2 + 3.0 * u * c3)
    acceleration = 2.0 * c2 + 6.0 * u * c3
    return value, rate, acceleration


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Tabulated:
    """One degree of freedom from a record (module docstring): q(t) = scale S(t + time_shift).

    knots (K,) s; value (K - 1, 4), and rate, acceleration (K - 1, 4) or None: piecewise
    cubic coefficients (:func:`spline_coefficients`) of q (m or rad), of the record's rate
    column and of its acceleration column; scale (dimensionless) and time_shift (s).
    """

    knots: jax.Array
    value: jax.Array
    rate: jax.Array | None
    acceleration: jax.Array | None
    scale: jax.Array
    time_shift: jax.Array

    def kinematics(self, t):
        """(q, q', q'') at time t (s) in m, m/s, m/s^2 (or rad, rad/s, rad/s^2)."""
        s = t + self.time_shift
        q, qd, qdd = _piecewise(self.knots, self.value, s)
        if self.rate is not None:
            qd, qdd, _ = _piecewise(self.knots, self.rate, s)
        if self.acceleration is not None:
            qdd = _piecewise(self.knots, self.acceleration, s)[0]
        return self.scale * q, self.scale * qd, self.scale * qdd

    def __call__(self, t):
        return self.kinematics(t)[0]

    @property
    def jump_times(self) -> tuple[float, ...]:
        return ()


def tabulated(t: np.ndarray, q: np.ndarray, rate: np.ndarray | None = None,
              acceleration: np.ndarray | None = None, scale: float = 1.0,
              time_shift: float = 0.0, cutoff: float = 0.0, dtype=None) -> Tabulated:
    """A :class:`Tabulated` from samples (numpy, SI units). ``cutoff`` (Hz, 0 = none)
    low-passes the columns that get differentiated (module docstring). Leaves are numpy
    float64 (``dtype=None``: host evaluation) or JAX arrays of ``dtype``."""
    t = np.asarray(t, float)
    filtered = (lambda v: lowpass(t, np.asarray(v, float), cutoff)) if cutoff > 0 else (  # noqa: E731
        lambda v: np.asarray(v, float))
    value = spline_coefficients(t, filtered(q) if rate is None else np.asarray(q, float))
    rate_c = None if rate is None else spline_coefficients(
        t, filtered(rate) if acceleration is None else np.asarray(rate, float))
    acc_c = None if acceleration is None else spline_coefficients(t, np.asarray(acceleration,
                                                                                 float))
    if dtype is None:
        arr = lambda v: None if v is None else np.asarray(v, float)  # noqa: E731
    else:
        arr = lambda v: None if v is None else jnp.asarray(v, dtype)  # noqa: E731
    return Tabulated(knots=arr(t), value=arr(value), rate=arr(rate_c), acceleration=arr(acc_c),
                     scale=arr(scale), time_shift=arr(time_shift))
