"""Rigid tank motion and the body force it induces in the tank-fixed frame (paper eqs. 12-15).

The tank is rigid. A tank-fixed point r (x from the left wall, z from the bottom) is at

    X(t) = x_s(t) e_x + z_s(t) e_z + c + R(theta(t)) (r - c)

in the inertial frame, with x_s the surge and z_s the heave displacement (m, along the
inertial +x and +z axes), theta the pitch angle, counter-clockwise positive (rad), c the
tank-fixed rotation centre (m) and R the rotation matrix. Newton's law in the tank frame then
gives the body force per unit mass (m/s^2)

    F = R^T [(0, -g) - xdd_s e_x - zdd_s e_z]   gravity, surge and heave, rotated into the tank
        + thetadd (z', -x')                     Euler
        + thetad^2 (x', z')                     centrifugal
        + 2 thetad (w, -u)                      Coriolis (does no work: F_cor . v = 0)

with (x', z') = r - c and (u, w) the tank-frame velocity. For small theta, no heave and c at
the origin this is eqs. (14)-(15) with the Coriolis sign corrected (PHYSICS_NOTES s.1). Heave
alone makes the body force (-xdd_s, -(g + zdd_s)): a time-varying gravity, which is what
makes sloshing parametric (docs/motion.md).

Each degree of freedom is one of: a :class:`~jaxslosh.motion.harmonic.Harmonic` table
([surge], [heave], [pitch]), an :class:`~jaxslosh.motion.spectrum.Irregular` sea state
([irregular_surge] ...), a column of a measured record ([motion],
:class:`~jaxslosh.motion.tabulated.Tabulated`), or ``None``. Harmonic and irregular motions
are differentiated by forward-mode autodiff, never by hand; a record gives its interpolant's
derivatives or its own rate and acceleration columns. A degree of freedom the scene does not
move is ``None`` and specialised away at trace time: without pitch the body force is uniform.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxslosh.motion.harmonic import Harmonic, harmonic, ramp_factor
from jaxslosh.motion.readers import MotionRecord, MotionRecordError
from jaxslosh.motion.spectrum import irregular
from jaxslosh.motion.tabulated import Tabulated, tabulated
from jaxslosh.scene import Scene

__all__ = ["Motion", "make_motion", "body_force", "max_frame_acceleration",
           "max_wall_stroke", "ramp_factor",
           "load_motion_record", "record_span", "with_record", "has_record", "describe",
           "Harmonic"]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Motion:
    """The rigid tank motion of one scene (a pytree; stack several to vmap over cases).

    ``surge(t)`` is x_s and ``heave(t)`` z_s in m, ``pitch(t)`` theta in rad (a
    :class:`Harmonic`, :class:`Irregular`, :class:`Tabulated`, or any callable of t);
    ``None`` where the scene has none, which specialises the body force at trace time.
    ``center`` is the tank-fixed rotation centre (m), ``gravity`` g (m/s^2).
    """

    surge: Callable | None
    pitch: Callable | None
    center: tuple[float, float] = field(metadata=dict(static=True))
    gravity: float = field(metadata=dict(static=True))
    heave: Callable | None = None

    def surge_kinematics(self, t):
        """(x_s, xd_s, xdd_s) at time t (m, m/s, m/s^2)."""
        return derivatives(self.surge, t)

    def heave_kinematics(self, t):
        """(z_s, zd_s, zdd_s) at time t (m, m/s, m/s^2)."""
        return derivatives(self.heave, t)

    def pitch_kinematics(self, t):
        """(theta, thetad, thetadd) at time t (rad, rad/s, rad/s^2)."""
        return derivatives(self.pitch, t)

    @property
    def jump_times(self) -> tuple[float, ...]:
        """Times (s) where some acceleration is discontinuous (ramp ends), for ODE solvers."""
        out = set()
        for q in (self.surge, self.heave, self.pitch):
            out.update(getattr(q, "jump_times", ()))
        return tuple(sorted(out))


def derivatives(q: Callable | None, t):
    """(q, q', q'') at t: the motion's own ``kinematics`` where it has one (records), else
    forward-mode autodiff of q(t); zeros for ``None``."""
    if q is None:
        zero = jnp.zeros_like(t)
        return zero, zero, zero
    if hasattr(q, "kinematics"):
        return q.kinematics(t)
    dq = lambda s: jax.jvp(q, (s,), (jnp.ones_like(s),))[1]  # noqa: E731
    value, velocity = jax.jvp(q, (t,), (jnp.ones_like(t),))
    _, acceleration = jax.jvp(dq, (t,), (jnp.ones_like(t),))
    return value, velocity, acceleration


# ---------------------------------------------------------------------------- records
def _resolve(name: str, scene: Scene) -> Path:
    from jaxslosh.output.records import RecordError, resolve_record

    try:
        return resolve_record(name, scene.source)
    except RecordError as exc:
        raise MotionRecordError(str(exc).replace("record.file", "motion.file")) from None


@functools.lru_cache(maxsize=16)
def _read(fmt: str, path: str, rotation_path: str, columns: tuple, angle_unit: str,
          mtimes: tuple) -> MotionRecord:
    from jaxslosh.motion.readers import read_dualsphysics, read_openfoam, read_table

    if fmt == "table":
        return read_table(path, columns, angle_unit)
    if fmt == "openfoam":
        return read_openfoam(path)
    return read_dualsphysics(path or None, rotation_path or None, angle_unit)


def load_motion_record(scene: Scene) -> MotionRecord:
    """The scene's [motion] record, parsed (and cached while the files are unchanged)."""
    spec = scene.motion
    path = str(_resolve(spec.file, scene)) if spec.file else ""
    rotation = str(_resolve(spec.rotation_file, scene)) if spec.rotation_file else ""
    mtimes = tuple(Path(p).stat().st_mtime_ns for p in (path, rotation) if p)
    return _read(spec.format, path, rotation, tuple(spec.columns), spec.angle_unit, mtimes)


def record_span(scene: Scene) -> tuple[float, float]:
    """(first, last) record time (s) that a run of the scene reads: time_shift to
    time_shift + duration."""
    return scene.motion.time_shift, scene.motion.time_shift + scene.run.duration


def _record_motion(scene: Scene, record: MotionRecord, dof: str, dtype):
    if dof not in record.degrees_of_freedom():
        return None
    spec = scene.motion
    cols = record.columns
    return tabulated(record.time, cols[dof], cols.get(f"{dof}_rate"),
                     cols.get(f"{dof}_acceleration"), scale=spec.scale,
                     time_shift=spec.time_shift, cutoff=spec.cutoff, dtype=dtype)


# ---------------------------------------------------------------------------- scene -> motion
def _harmonic_of(scene: Scene, table, keep_zero: bool, dtype):
    amplitude = table.amplitude_deg if hasattr(table, "amplitude_deg") else table.amplitude
    if amplitude == 0.0 and not keep_zero:
        return None
    if hasattr(table, "amplitude_deg"):
        amplitude = math.radians(amplitude)
    return harmonic(amplitude, scene.motion_frequency(table), math.radians(table.phase_deg),
                    table.start, table.ramp, dtype)


def _irregular_of(scene: Scene, table, keep_zero: bool, dtype):
    amplitude = (math.radians(table.significant_amplitude_deg)
                 if hasattr(table, "significant_amplitude_deg") else table.significant_amplitude)
    if amplitude == 0.0 and not keep_zero:
        return None
    peak = scene.peak_frequency(table)
    ramp = table.ramp if table.ramp is not None else 2 * (2 * math.pi / peak)
    return irregular(amplitude, peak, table.gamma if table.spectrum == "jonswap" else 1.0,
                     table.components, tuple(table.band), table.seed, ramp, dtype)


def make_motion(scene: Scene, keep_zero: bool = False, dtype=None) -> Motion:
    """Build the :class:`Motion` of a scene (module docstring). A motion of zero amplitude is
    dropped (specialised away) unless ``keep_zero``: a batch keeps it so that all its cases
    share one traced program. Leaves are floats / float64 numpy (``dtype=None``, host use) or
    JAX arrays of ``dtype``."""
    record = load_motion_record(scene) if scene.motion is not None else None

    def build(dof: str, table, irregular_table):
        if table is not None:
            return _harmonic_of(scene, table, keep_zero, dtype)
        if irregular_table is not None:
            return _irregular_of(scene, irregular_table, keep_zero, dtype)
        if record is not None:
            return _record_motion(scene, record, dof, dtype)
        return None

    return Motion(surge=build("x", scene.surge, scene.irregular_surge),
                  pitch=build("theta", scene.pitch, scene.irregular_pitch),
                  heave=build("z", scene.heave, scene.irregular_heave),
                  center=scene.pitch_center, gravity=scene.fluid.gravity)


def with_record(motion: Motion, scale=None, time_shift=None) -> Motion:
    """The motion with the ``scale`` and/or ``time_shift`` (s) of every record-driven degree of
    freedom replaced (traced values welcome: the derivative of a run with respect to them)."""
    def replace(q):
        if not isinstance(q, Tabulated):
            return q
        return dataclasses.replace(
            q, scale=q.scale if scale is None else jnp.asarray(scale, q.value.dtype),
            time_shift=q.time_shift if time_shift is None else jnp.asarray(time_shift,
                                                                            q.value.dtype))

    return dataclasses.replace(motion, surge=replace(motion.surge), heave=replace(motion.heave),
                               pitch=replace(motion.pitch))


def has_record(motion: Motion) -> bool:
    """Whether some degree of freedom of the motion comes from a record."""
    return any(isinstance(q, Tabulated) for q in (motion.surge, motion.heave, motion.pitch))


def describe(scene: Scene) -> list[str]:
    """One line per moving degree of freedom of a scene: its source and numbers
    (``jaxslosh check``)."""
    lines = []
    record = load_motion_record(scene) if scene.motion is not None else None
    for dof, name, table, irr, unit in (("x", "surge", scene.surge, scene.irregular_surge, "m"),
                                         ("z", "heave", scene.heave, scene.irregular_heave, "m"),
                                         ("theta", "pitch", scene.pitch, scene.irregular_pitch,
                                          "deg")):
        if table is not None:
            amp = table.amplitude_deg if unit == "deg" else table.amplitude
            w = scene.motion_frequency(table)
            lines.append(f"{name}: harmonic, amplitude {amp:g} {unit}, omega = {w:.4g} rad/s "
                         f"({w / scene.omega1:.3g} omega1), start {table.start!r}, ramp "
                         f"{table.ramp:g} s")
        elif irr is not None:
            amp = irr.significant_amplitude_deg if unit == "deg" else irr.significant_amplitude
            wp = scene.peak_frequency(irr)
            q = _irregular_of(scene, irr, True, None)
            d_omega = float(q.frequency[1] - q.frequency[0])   # the bin width
            lines.append(f"{name}: {irr.spectrum}, significant amplitude {amp:g} {unit}, T_p = "
                         f"{2 * math.pi / wp:.4g} s ({wp / scene.omega1:.3g} omega1), "
                         f"{irr.components} components, seed {irr.seed}, ramp {q.ramp:.3g} s; "
                         f"repeats after {2 * math.pi / d_omega:.4g} s")
        elif record is not None and dof in record.degrees_of_freedom():
            cols = record.columns
            how = ("its rate and acceleration columns" if f"{dof}_rate" in cols and
                   f"{dof}_acceleration" in cols else "its rate column and the spline's "
                   "derivative" if f"{dof}_rate" in cols else "the spline's derivatives"
                   + (f" after a {scene.motion.cutoff:g} Hz low-pass" if scene.motion.cutoff
                      else ""))
            lines.append(f"{name}: record {record.source} ({record.time.size} samples, "
                         f"{record.time[0]:g}-{record.time[-1]:g} s; scale "
                         f"{scene.motion.scale:g}, time shift {scene.motion.time_shift:g} s), "
                         f"rates from {how}")
    return lines


# ---------------------------------------------------------------------------- body force
def body_force(motion: Motion, t, position, velocity=None):
    """Tank-frame body force per unit mass F (m/s^2) at ``position`` (..., 2) and time t (s).

    ``velocity`` (..., 2) enters only through the Coriolis term; pass ``None`` for points at
    rest in the tank frame (walls, sensors).
    """
    g = motion.gravity
    _, _, surge_acc = motion.surge_kinematics(t)
    if motion.heave is None:
        vertical = -g
    else:
        vertical = -g - motion.heave_kinematics(t)[2]
    if motion.pitch is None:
        # No rotation: F = (-xdd_s, -(g + zdd_s)), uniform in space.
        fx = -surge_acc * jnp.ones(position.shape[:-1], position.dtype)
        fz = vertical * jnp.ones(position.shape[:-1], position.dtype)
        return jnp.stack([fx, fz], axis=-1)
    theta, rate, rate_dot = motion.pitch_kinematics(t)
    cos, sin = jnp.cos(theta), jnp.sin(theta)
    # R^T [(-xdd_s, -g - zdd_s)]: inertial gravity + translation reaction, in the tank frame.
    ax_inertial, az_inertial = -surge_acc, vertical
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


def _host_rates(q, t: np.ndarray):
    """(|q'| max, |q''| max) over the sample times, on the host in float64 numpy."""
    if q is None:
        return 0.0, 0.0
    if hasattr(q, "rate_bounds"):
        return q.rate_bounds()
    if hasattr(q, "kinematics"):
        _, rate, acc = q.kinematics(t)
        return float(np.max(np.abs(rate))), float(np.max(np.abs(acc)))
    step = 1e-4
    before, now, after = (np.asarray(q(t + s), float) for s in (-step, 0.0, step))
    rate = (after - before) / (2 * step)
    acc = (after - 2 * now + before) / step**2
    return float(np.max(np.abs(rate))), float(np.max(np.abs(acc)))


def _sample_times(duration: float) -> np.ndarray:
    """The host-side sample times (s) over [0, duration] of the a-priori motion bounds: at
    least 2000 and 200 per second."""
    return np.linspace(0.0, duration, max(2000, int(200 * duration)))


def _host_stroke(q, t: np.ndarray) -> float:
    """The range max q - min q over the sample times (m or rad), on the host in float64
    numpy; for an irregular sea, whose every seed must get the same sound speed, 6 sqrt(m0)
    (three significant amplitudes 2 sqrt(m0) over two: a Gaussian sea's largest excursion in
    N waves is about sqrt(2 ln N) sqrt(m0) to either side, 3.0 sqrt(m0) at N = 100)."""
    if q is None:
        return 0.0
    if hasattr(q, "rate_bounds"):
        return float(6.0 * np.sqrt(0.5 * np.sum(np.asarray(q.amplitude, float) ** 2)))
    x = np.asarray(q.kinematics(t)[0] if hasattr(q, "kinematics") else q(t), float)
    return float(np.max(x) - np.min(x))


def max_wall_stroke(motion: Motion, duration: float, length: float) -> float:
    """The stroke s (m) of the end walls over [0, duration]: the range of the surge x_s plus
    the walls' vertical travel under pitch, l sin(range of theta / 2) (l sin theta_a for
    +-theta_a). Heave moves the whole tank and none of it relative to the liquid. In shallow
    water a wall sweeping s piles the liquid up by about s at the wall, and liquid falling
    back from there reaches sqrt(2 g s): the speed scale of bores and run-ups
    (:attr:`jaxslosh.scene.Scene.speed_scale`)."""
    t = _sample_times(duration)
    theta = min(_host_stroke(motion.pitch, t), math.pi)
    return _host_stroke(motion.surge, t) + length * math.sin(0.5 * theta)


def max_frame_acceleration(motion: Motion, duration: float, extent: float) -> float:
    """An upper bound of |F| (m/s^2) over [0, duration] for points within ``extent`` m of the
    rotation centre, for the force condition on dt: max |xdd_s| + g + max |zdd_s| + extent
    (max |thetadd| + max thetad^2), the frame force bounded term by term.

    Evaluated on the host in float64 numpy (validating a scene starts no JAX backend):
    harmonic motions by central differences of step 1e-4 s sampled finely (error ~1e-8 of
    A omega^2 for omega < 10 rad/s, immaterial for a bound), records from their interpolant
    at the sample times, irregular motions by their phase-independent bound
    (:meth:`Irregular.rate_bounds`), so every seed of an ensemble gets the same dt. The
    simulation itself differentiates the motion exactly."""
    t = _sample_times(duration)
    _, surge_acc = _host_rates(motion.surge, t)
    _, heave_acc = _host_rates(motion.heave, t)
    rate, rate_dot = _host_rates(motion.pitch, t)
    return float(surge_acc + motion.gravity + heave_acc + extent * (rate_dot + rate**2))
