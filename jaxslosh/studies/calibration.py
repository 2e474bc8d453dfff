"""Calibration of continuous scene parameters against a measured probe record, by gradient
descent through the whole simulation.

The misfit (m^2) of a model probe series eta(t; p) against a record (t_k, eta_k) is

    L(p) = (1 / K) sum_k (eta(t_k; p) - eta_k)^2,      t_k in the fitting window [t0, t1],

with the model series (sampled every run.output_interval) linearly interpolated at the
record's own times; its square root is the RMS error that ``records.compare`` reports.

SPH tier (``numerics.alpha``, ``numerics.beta``, ``numerics.sound_speed``): reverse-mode
``jax.grad`` through every leap-frog step. The run is a ``lax.scan`` over output intervals,
each interval a ``jax.checkpoint``-ed ``lax.scan`` over its steps: the backward pass keeps one
(state, neighbour list) carry per output interval and recomputes the steps of one interval at a
time, so memory grows with the number of outputs, not with the number of steps (10 s at
dx = 0.02, 29,500 steps: peak 3.5 GiB against 1.0 GiB for the forward run,
``python benchmarks/calibration.py gradient``). Neighbour lists are rebuilt inside the
step as in a forward run: their integer indices carry no derivative, the positions do (the
derivative of a run is that of its sequence of neighbour sets, which is piecewise constant in
p). Padded neighbour slots and coincident particles add exactly zero to every rate and its
derivative (forces.pair_geometry; the kernel is written in r^2, no sqrt). The capacity of the
list is that of a forward run of the starting scene; an overflow during calibration grows it
and retraces, as the driver does. The time step stays that of the starting scene (a run's dt
is static); a sound speed above the stability limit of that dt is clipped to it. A new sound
speed restarts from the hydrostatic density of its own equation of state (eq. 16).

The exact derivative of a long SPH run is chaotic. Particle-scale perturbations grow
exponentially along the trajectory, and so does the adjoint: measured on the Faltinsen scene
(misfit in alpha at alpha = 0.05 against a +-10 % central difference of the same runs), the
two agree within 3-6 % for windows of 1-2 s at dx = 0.04, differ 4x at 3 s and 80x with the
wrong sign at 8 s; over 10 s at dx = 0.02 the adjoint reaches 1e15 (the secant slope is
~1e-2). The calibration therefore truncates the adjoint (truncated backpropagation through
time): the run is cut into segments of ``segment`` seconds (default 1 s, 50 outputs), and the
state at the start of each segment is held constant in the derivative (its value is that of
the one continuous forward run). The gradient is then the sum of each segment's own
sensitivity: finite and of bounded size, but biased (it misses how a parameter's effect in
earlier segments carries into later ones; at a 2 s window at dx = 0.05 it is 35 % larger
than the exact one with 1 s segments). It vanishes where the residual does, so the parameter
of a record made by the simulator itself is a fixed point (recovered within 10 % in
tests/test_calibration.py), and the calibration reports the iterate of lowest *exact*
misfit. ``segment = 0`` (or None) gives the exact derivative, right for windows up to a
couple of seconds.

How the derivative is taken (``ad_mode``; the result is the same derivative to float32
round-off, tests/test_calibration.py): "reverse" is the adjoint above (one backward pass for
any number of parameters, each step recomputed from its carry: 6-8x a forward run, and memory
that grows with the number of outputs). "forward" carries the tangent of the state with
respect to a parameter along the run with it (``jax.jvp``; one such run per parameter), in
the forward run's own loops: no backward pass, no stored trajectory (the memory of a forward
run plus one tangent state), and no scatter-adds (the tangent of a neighbour gather is a
gather); its cost grows with the number of parameters. The
truncation is the same: the tangent is reset to zero at each segment's start. "auto" (the
default) takes forward mode for up to FORWARD_MODE_MAX_PARAMS parameters and reverse mode
above (measured in docs/performance.md).

Modal tier (``modal.damping``, models "linear" and "second_order"): the damping ratio xi of
every mode, through diffrax's reverse-mode adjoint of the modal ODEs (PHYSICS_NOTES s.2).

Parameters are kept positive by optimising u = log p with optax's Adam; ``history/grad_<p>``
holds the derivative dL/dp in physical units (m^2 per unit of p).
"""

from __future__ import annotations

import dataclasses
import math
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxslosh.engine.health import (
    MAX_NEIGHBOR_GROWTH,
    SimulationError,
    clumping_message,
    grown_capacity,
    health_failure,
)
from jaxslosh.engine.program import case_inputs, make_simulation, rebalanced
from jaxslosh.output.records import load_record
from jaxslosh.runtime import float64, with_float64
from jaxslosh.scene import Scene, SceneError

__all__ = ["CALIBRATABLE", "CalibrationError", "CalibrationResult", "Misfit", "calibrate",
           "parse_param", "make_misfit", "sph_misfit", "modal_misfit", "misfit_of",
           "AD_MODES", "FORWARD_MODE_MAX_PARAMS", "resolved_ad_mode", "forward_value_and_grad"]

# name -> (tier, what it is, unit)
CALIBRATABLE: dict[str, tuple[str, str, str]] = {
    "numerics.alpha": ("sph", "Monaghan artificial viscosity alpha, eq. (9)", ""),
    "numerics.beta": ("sph", "Monaghan artificial viscosity beta, eq. (9)", ""),
    "numerics.sound_speed": ("sph", "artificial sound speed c0, eq. (16)", "m/s"),
    "numerics.delta": ("sph", "density-diffusion coefficient delta (with "
                       "numerics.density_diffusion)", ""),
    "numerics.wall_viscosity": ("sph", "factor on the artificial viscosity between fluid "
                                "and wall particles, eq. (9)", ""),
    "numerics.smagorinsky": ("sph", "Smagorinsky constant C_s of the eddy viscosity (with "
                             "numerics.eddy_viscosity)", ""),
    "fluid.viscosity": ("sph", "kinematic viscosity nu of the laminar term and the [damping] "
                        "boundary layers", "m^2/s"),
    "damping.breadth": ("sph", "tank breadth b of the [damping] boundary layers", "m"),
    "modal.damping": ("modal", "damping ratio xi of every mode (modal models)", ""),
    "motion.scale": ("any", "factor on the [motion] record (every model)", ""),
}
# Differentiable but not calibratable by log-parametrised descent (it may be 0 or negative):
# available to sph_misfit / modal_misfit and Misfit.value_and_grad.
GRADIENT_ONLY = {"motion.time_shift": ("any", "time shift of the [motion] record", "s")}
# Truncated-adjoint segment (s): the derivative of a long SPH run is chaotic (module docstring).
DEFAULT_SEGMENT = 1.0
# How the SPH tier differentiates (module docstring): "forward" carries a tangent per
# parameter along a run, "reverse" runs the adjoint backward; "auto" takes forward mode for
# up to this many parameters (benchmarks/calibration.py gradient: measured ratios to a forward
# run in docs/performance.md).
AD_MODES = ("auto", "forward", "reverse")
FORWARD_MODE_MAX_PARAMS = 2
_SPH_FIELD = {"numerics.alpha": "alpha", "numerics.beta": "beta", "numerics.sound_speed": "c0",
              "numerics.delta": "delta", "numerics.wall_viscosity": "wall_viscosity",
              "numerics.smagorinsky": "smagorinsky", "fluid.viscosity": "nu",
              "damping.breadth": "breadth"}


class CalibrationError(SceneError):
    """Bad calibration input; the message names the option or key and what is allowed."""


def parse_param(text: str) -> tuple[str, float | None]:
    """``"numerics.alpha"`` or ``"numerics.alpha=0.05"`` (a starting value) -> (name, start)."""
    name, _, start = text.partition("=")
    name = name.strip()
    if name not in CALIBRATABLE:
        raise CalibrationError(f"--param {name}: not a calibratable parameter; allowed: "
                               f"{', '.join(CALIBRATABLE)}")
    if not start:
        return name, None
    try:
        value = float(start)
    except ValueError:
        raise CalibrationError(f"--param {name}: starting value {start!r} is not a number"
                               ) from None
    if not (math.isfinite(value) and value > 0):
        raise CalibrationError(f"--param {name}: starting value must be a positive finite "
                               f"number (the parameter is optimised as log p), got {start}")
    return name, value


def scene_value(scene: Scene, name: str) -> float:
    """The current value of a calibratable parameter in a scene."""
    if name == "numerics.alpha":
        return scene.numerics.alpha
    if name == "numerics.beta":
        return scene.numerics.beta
    if name == "numerics.sound_speed":
        return scene.sound_speed
    if name == "numerics.delta":
        if scene.numerics.density_diffusion == "none":
            raise CalibrationError("--param numerics.delta: the scene has no density "
                                   'diffusion; set numerics.density_diffusion = "antuono" '
                                   '(the default), "fourtakas" or "molteni"')
        return scene.numerics.delta
    if name == "numerics.wall_viscosity":
        return scene.numerics.wall_viscosity
    if name == "numerics.smagorinsky":
        if scene.numerics.eddy_viscosity == "none":
            raise CalibrationError("--param numerics.smagorinsky: the scene has no eddy "
                                   'viscosity; set numerics.eddy_viscosity = "smagorinsky"')
        return scene.numerics.smagorinsky
    if name == "fluid.viscosity":
        if not scene.numerics.laminar_viscosity and scene.damping is None:
            raise CalibrationError("--param fluid.viscosity: nothing in the scene uses it; set "
                                   "numerics.laminar_viscosity = true or add a [damping] table")
        return scene.fluid.viscosity
    if name == "damping.breadth":
        if scene.damping is None or scene.damping.breadth is None:
            raise CalibrationError("--param damping.breadth: the scene has no [damping] "
                                   "breadth; add [damping] breadth = <b in m>")
        return scene.damping.breadth
    if name in ("motion.scale", "motion.time_shift"):
        if scene.motion is None:
            raise CalibrationError(f"--param {name}: the scene has no [motion] record")
        return scene.motion.scale if name == "motion.scale" else scene.motion.time_shift
    damping = scene.modal_settings.damping
    if isinstance(damping, tuple):
        if len(set(damping)) > 1:
            raise CalibrationError("modal.damping: calibration fits one ratio for all modes; "
                                   "give a single value (or --param modal.damping=START)")
        damping = damping[0]
    return float(damping)


def with_values(scene: Scene, values: dict[str, float]) -> Scene:
    """The scene with the parameters set to ``values`` ({name: value})."""
    return scene.replace(**{k: float(v) for k, v in values.items()})


# ---------------------------------------------------------------------------- misfits
@dataclass(frozen=True)
class Misfit:
    """A differentiable misfit of one scene against a record over a window.

    ``value_and_grad(p)`` takes the physical parameter values (K,) in the order of ``names``
    and returns (L in m^2, dL/dp (K,), info dict); ``times`` (s) are the output times of the
    series it compares.
    """

    names: tuple[str, ...]
    scene: Scene
    record_time: np.ndarray
    record_elevation: np.ndarray
    window: tuple[float, float]
    times: np.ndarray
    _state: dict = field(repr=False, default_factory=dict)

    def value_and_grad(self, values) -> tuple[float, np.ndarray, dict]:
        with float64():
            return self._state["value_and_grad"](np.asarray(values, float))

    def value(self, values) -> float:
        """L (m^2) only (a forward run)."""
        with float64():
            return self._state["value"](np.asarray(values, float))


def _window_points(record_time, record_elevation, window, t_model_end):
    t0, t1 = window
    keep = (record_time >= t0) & (record_time <= min(t1, t_model_end))
    if keep.sum() < 2:
        raise CalibrationError(f"--window {t0} {t1}: fewer than two record points fall in "
                               f"the window (record spans {record_time[0]:.3f}-"
                               f"{record_time[-1]:.3f} s)")
    return record_time[keep], record_elevation[keep]


def misfit_of(times, series, t_rec, eta_rec):
    """L (m^2) of a series (T,) sampled at ``times`` against record points (eq. at the top)."""
    model = jnp.interp(jnp.asarray(t_rec, series.dtype), jnp.asarray(times, series.dtype),
                       series)
    return jnp.mean((model - jnp.asarray(eta_rec, series.dtype)) ** 2)


def sph_series_fn(sim, names: tuple[str, ...], n_outputs: int, probe: int,
                  segment_outputs: int | None = None, remat_steps: bool = True,
                  forward_loop: bool = False):
    """The probe series of an SPH simulation as a function of parameter values:
    ``series(values (K,), nbrs) -> (elevation (n_outputs + 1,) in m at t = 0, dt_out, ...,
    info)``, differentiable in ``values``; ``nbrs`` is a neighbour list of the initial
    positions. The engine's gradient mode
    (:meth:`jaxslosh.engine.program.Simulation.gradient_series`): checkpointed per output
    interval (and per step with ``remat_steps``; with ``forward_loop`` the forward run's own
    while loops, for forward-mode derivatives), truncated every ``segment_outputs`` outputs
    (module docstring). ``info`` holds
    the list's overflow flag and the health rows of every output
    (:mod:`jaxslosh.engine.health`), for the same stops as a forward run."""
    start = case_inputs(sim.scene, sim.system)

    def measure(inputs, state):
        return sim.elevation(inputs, state)[probe]

    def series(values, nbrs0):
        values = jnp.asarray(values, sim.system.dtype)
        params = dataclasses.replace(
            start.params, **{_SPH_FIELD[n]: values[i] for i, n in enumerate(names)
                             if n in _SPH_FIELD})
        if "numerics.sound_speed" in names:
            # Hydrostatic start of the new equation of state, inverse of eq. (16).
            inputs = rebalanced(start, params)
        else:
            inputs = dataclasses.replace(start, params=params)
        inputs = dataclasses.replace(inputs, motion=_record_motion(inputs.motion, names,
                                                                   values))
        inputs = sim.settled(inputs, nbrs0)        # numerics.settle (a constant in the gradient)
        state0 = sim.init(inputs, nbrs0)
        _, nbrs, rows = sim.gradient_series(inputs, state0, nbrs0, n_outputs, measure,
                                            segment_outputs, remat_steps, forward_loop)
        elevation = jnp.concatenate([measure(inputs, state0)[None], rows.pop("measure")])
        return elevation, dict(overflow=nbrs.did_buffer_overflow, health=rows)

    return series


def _record_motion(motion, names, values):
    """``motion`` with the record scale / time shift of ``values`` where ``names`` has them."""
    from jaxslosh.motion import has_record, with_record

    wanted = {n: values[i] for i, n in enumerate(names) if n.startswith("motion.")}
    if not wanted:
        return motion
    if not has_record(motion):
        raise CalibrationError(f"--param {', '.join(wanted)}: the scene's motion has no "
                               "[motion] record")
    return with_record(motion, scale=wanted.get("motion.scale"),
                       time_shift=wanted.get("motion.time_shift"))


def _stop_if_unhealthy(sim, info) -> None:
    """Raise the :class:`~jaxslosh.engine.health.SimulationError` a forward run of the same
    scene gives, if the misfit's run went bad."""
    health = {k.removeprefix("health/"): np.asarray(v) for k, v in info["health"].items()}
    n = len(health["finite"])
    steps = sim.system.steps_per_output * (np.arange(n) + 1)
    failure = health_failure(health, steps * sim.system.dt, steps)
    if failure is not None:
        raise SimulationError(failure[1], failure[2])


@with_float64
def sph_misfit(scene: Scene, record_time, record_elevation, names: tuple[str, ...],
               window: tuple[float, float], neighbor_capacity: int | None = None,
               probe: int | None = None, segment: float | None = DEFAULT_SEGMENT,
               ad_mode: str = "auto") -> Misfit:
    """The :class:`Misfit` of an SPH scene (see the module docstring). The run covers
    [0, t1]; ``neighbor_capacity`` sets the initial slots per particle (default: those of the
    still lattice, grown on overflow). ``segment`` (s) truncates the derivative every that
    many seconds (None or 0: the exact derivative of the whole run); ``ad_mode`` ("auto",
    "forward", "reverse") is how it is taken (module docstring)."""
    _check_ad_mode(ad_mode)
    t1 = window[1]
    run = scene.run
    n_outputs = int(math.ceil(t1 / run.output_interval - 1e-9))
    # The scene's own duration where it covers the window, so that dt (which depends on the
    # largest frame acceleration over the run) is that of the forward runs before and after.
    # No energy budget in the misfit: it is not differentiated, and would cost ~10 % a step.
    sim = make_simulation(scene if run.duration >= t1 else
                          scene.replace(**{"run.duration": n_outputs * run.output_interval}),
                          energy_budget=False)
    times = np.arange(n_outputs + 1) * run.output_interval
    t_rec, eta_rec = _window_points(np.asarray(record_time), np.asarray(record_elevation),
                                    window, times[-1])
    probe = _probe_index(scene, probe)
    seg_outputs = (int(round(segment / run.output_interval)) or 1) if segment else None
    c_max = _max_sound_speed(sim)
    state: dict = {}

    def loss_of(**loops):
        series = sph_series_fn(sim, names, n_outputs, probe, seg_outputs, **loops)

        def loss(values, nbrs0):
            elevation, info = series(values, nbrs0)
            return misfit_of(times, elevation, t_rec, eta_rec), info
        return loss

    start = sim.system.all_positions(sim.system.initial_position)
    state["nbrs"] = sim.system.neighbors.allocate(start, neighbor_capacity)
    # The misfit alone and its forward-mode derivative take the forward run's own loops
    # (while loops, the list loop-invariant between rebuilds: nothing is kept for a backward
    # pass, and a while loop carries tangents as well as values); reverse mode the scans.
    forward_loss = loss_of(remat_steps=False, forward_loop=True)
    forward = resolved_ad_mode(ad_mode, len(names)) == "forward"
    grad_fn = jax.jit(forward_value_and_grad(forward_loss) if forward
                      else jax.value_and_grad(loss_of(), has_aux=True))
    value_fn = jax.jit(forward_loss)

    def _checked(values):
        values = np.asarray(values, float)
        for i, n in enumerate(names):
            if n == "numerics.sound_speed" and values[i] > c_max:
                raise CalibrationError(f"numerics.sound_speed: {values[i]:.3g} m/s is above "
                                       f"the stability limit {c_max:.3g} m/s of the fixed dt")
        return values

    base_capacity = int(state["nbrs"].max_occupancy)

    def _call(fn, values):
        while True:
            out = jax.device_get(fn(_checked(values), state["nbrs"]))
            info = out[1] if fn is value_fn else out[0][1]
            if not bool(info["overflow"]):
                _stop_if_unhealthy(sim, info)
                return out
            capacity = int(state["nbrs"].max_occupancy)
            if grown_capacity(capacity) > MAX_NEIGHBOR_GROWTH * base_capacity:
                steps = n_outputs * sim.system.steps_per_output
                raise SimulationError(clumping_message(base_capacity, capacity, 0,
                                                       sim.system.dt, steps), "clumping")
            state["nbrs"] = sim.system.neighbors.allocate(start, grown_capacity(capacity))

    def value_and_grad(values):
        (value, info), grad = _call(grad_fn, values)
        info = dict(rebuilds=int(np.sum(info["health"]["health/rebuilds"])),
                    max_density_error=float(np.max(info["health"]["health/max_density_error"])),
                    finite=bool(np.all(info["health"]["health/finite"])),
                    neighbor_capacity=int(state["nbrs"].max_occupancy))
        return float(value), np.asarray(grad, float), info

    def value(values):
        value, _ = _call(value_fn, values)
        return float(value)

    state.update(value_and_grad=value_and_grad, value=value, c_max=c_max,
                 ad_mode="forward" if forward else "reverse")
    return Misfit(names=names, scene=scene, record_time=t_rec, record_elevation=eta_rec,
                  window=window, times=times, _state=state)


def _check_ad_mode(ad_mode: str) -> None:
    if ad_mode not in AD_MODES:
        raise CalibrationError(f"--ad-mode: {ad_mode!r} is not one of {', '.join(AD_MODES)}")


def resolved_ad_mode(ad_mode: str, n_params: int) -> str:
    """"forward" or "reverse": ``ad_mode`` with "auto" resolved for ``n_params`` parameters
    (forward mode up to FORWARD_MODE_MAX_PARAMS)."""
    _check_ad_mode(ad_mode)
    if ad_mode == "auto":
        return "forward" if n_params <= FORWARD_MODE_MAX_PARAMS else "reverse"
    return ad_mode


def forward_value_and_grad(loss):
    """Forward-mode ``value_and_grad`` of ``loss(values (K,), *args) -> (scalar, aux)``:
    ((value, aux), dvalue/dvalues (K,)): one run carrying one tangent (``jax.jvp``) per unit
    vector, one after another (``lax.map``; each run recomputes the values: measured on the
    Faltinsen scene at dx = 0.02, K tangents batched by ``jax.vmap`` in one run cost more,
    6.0x and 11.7x a forward run for K = 2 and 3, than K runs of one). The pair sums
    reduce their tangents in one pass (:func:`~jaxslosh.sph.forces.tangent_sums_fused`)."""
    from jaxslosh.sph.forces import tangent_sums_fused

    def value_and_grad(values, *args):
        values = jnp.asarray(values)

        def along(tangent):
            return jax.jvp(lambda v: loss(v, *args), (values,), (tangent,), has_aux=True)

        with tangent_sums_fused():
            if values.shape[0] == 1:
                value, slope, aux = along(jnp.ones_like(values))
                return (value, aux), slope[None]
            value, slope, aux = jax.lax.map(along, jnp.eye(values.shape[0],
                                                           dtype=values.dtype))
        return (value[0], jax.tree.map(lambda x: x[0], aux)), slope

    return value_and_grad


def _max_sound_speed(sim) -> float:
    """The largest c0 (m/s) for which the fixed dt stays within the CFL limit 0.5."""
    from jaxslosh.sph.integrate import STABLE_CFL

    sc = sim.scene
    return STABLE_CFL * sc.smoothing_length / sim.system.dt - math.sqrt(
        sc.fluid.gravity * sc.fluid.depth)


@with_float64
def modal_misfit(scene: Scene, record_time, record_elevation, window: tuple[float, float],
                 probe: int | None = None, names: tuple[str, ...] = ("modal.damping",)
                 ) -> Misfit:
    """The :class:`Misfit` of a modal scene (model "linear" or "second_order") in its damping
    ratio xi (``modal.damping``, the same for every mode) and/or the [motion] record's
    ``motion.scale`` / ``motion.time_shift``; gradient through diffrax."""
    from jaxslosh.modal import probe_elevation, solve_modal
    from jaxslosh.motion import make_motion

    run = scene.run
    n_outputs = int(math.ceil(window[1] / run.output_interval - 1e-9))
    times = np.arange(n_outputs + 1) * run.output_interval
    t_rec, eta_rec = _window_points(np.asarray(record_time), np.asarray(record_elevation),
                                    window, times[-1])
    probe = _probe_index(scene, probe)
    modes = scene.modal_settings.modes
    second = scene.model == "second_order"

    names = tuple(names)
    motion0 = make_motion(scene, dtype=jnp.float64)

    def loss(values):
        xi = (jnp.full((modes,), values[names.index("modal.damping")], jnp.float64)
              if "modal.damping" in names else None)
        motion = _record_motion(motion0, names, values)
        sol = solve_modal(scene, times, damping=xi, second_order=second, motion=motion)
        return misfit_of(times, probe_elevation(scene, sol)[:, probe], t_rec, eta_rec)

    grad_fn = jax.jit(jax.value_and_grad(loss))
    value_fn = jax.jit(loss)

    def value_and_grad(values):
        value, grad = jax.device_get(grad_fn(jnp.asarray(values, jnp.float64)))
        return float(value), np.asarray(grad, float), {}

    state = dict(value_and_grad=value_and_grad,
                 value=lambda v: float(value_fn(jnp.asarray(v, jnp.float64))))
    return Misfit(names=names, scene=scene, record_time=t_rec,
                  record_elevation=eta_rec, window=window, times=times, _state=state)


@with_float64
def make_misfit(scene: Scene, record: str | Path | None, names, window=None,
                neighbor_capacity: int | None = None,
                segment: float | None = DEFAULT_SEGMENT, ad_mode: str = "auto") -> Misfit:
    """Check the input and build the :class:`Misfit` of the scene's tier. ``record`` is a
    CSV path (default: the scene's [record] file); ``window`` (t0, t1) in s defaults to the
    scene's [record] window clipped to the run. ``segment`` (s, SPH) truncates the derivative
    (None or 0: the exact derivative of the run); ``ad_mode`` (SPH: "auto", "forward",
    "reverse") is how it is taken (module docstring)."""
    names = tuple(names)
    tier = _tier(scene, names)
    _check_ad_mode(ad_mode)
    t_rec, eta_rec = load_record(_record_path(scene, record))
    return _build_misfit(tier, scene, t_rec, eta_rec, names, _window(scene, window, t_rec),
                         neighbor_capacity, segment, ad_mode)


def _build_misfit(tier, scene, t_rec, eta_rec, names, window, capacity, segment,
                  ad_mode="auto") -> Misfit:
    if tier == "modal":
        return modal_misfit(scene, t_rec, eta_rec, window, names=names)
    return sph_misfit(scene, t_rec, eta_rec, names, window, capacity, segment=segment,
                      ad_mode=ad_mode)


def _probe_index(scene: Scene, probe: int | None = None) -> int:
    """The probe the record belongs to: ``probe`` if given, else the scene's [record] probe."""
    if probe is not None:
        return probe
    return scene.record.probe if scene.record is not None else 0


def _record_path(scene: Scene, record) -> Path:
    from jaxslosh.output.records import resolve_record

    if record is None:
        if scene.record is None or not scene.record.file:
            raise CalibrationError("--record: the scene has no [record] file; give a CSV of "
                                   "t_s, eta_m")
        record = scene.record.file
    return resolve_record(str(record), scene.source)


def _window(scene: Scene, window, t_rec) -> tuple[float, float]:
    if window is None:
        rec = scene.record
        t0 = rec.t_start if rec is not None else 0.0
        t1 = rec.t_end if (rec is not None and rec.t_end is not None) else float(t_rec[-1])
        window = (t0, min(t1, scene.run.duration))
    t0, t1 = (float(w) for w in window)
    if not (math.isfinite(t0) and math.isfinite(t1) and 0 <= t0 < t1):
        raise CalibrationError(f"--window {t0} {t1}: needs 0 <= t0 < t1 (s)")
    return t0, t1


def _tier(scene: Scene, names: tuple[str, ...]) -> str:
    if not names:
        raise CalibrationError("--param: give at least one parameter, e.g. --param "
                               "numerics.alpha")
    if len(set(names)) != len(names):
        raise CalibrationError(f"--param: a parameter is given twice: {', '.join(names)}")
    model = scene.model
    if model == "auto":
        raise CalibrationError("model: calibration needs a fixed model; set model = \"sph\", "
                               "\"linear\" or \"second_order\" (e.g. --set model=sph)")
    tier = "modal" if model in ("linear", "second_order") else "sph"
    for n in names:
        if CALIBRATABLE[n][0] not in (tier, "any"):
            allowed = [k for k, v in CALIBRATABLE.items() if v[0] in (tier, "any")]
            raise CalibrationError(f"--param {n}: not a parameter of model = {model!r}; "
                                   f"allowed: {', '.join(allowed)}")
        scene_value(scene, n)   # a parameter the scene does not use: its error, before compute
    return tier


# ---------------------------------------------------------------------------- the optimiser
@dataclass(frozen=True)
class CalibrationResult:
    """History and outcome of :func:`calibrate` (also in ``out/calibration.h5``)."""

    names: tuple[str, ...]
    history: dict[str, np.ndarray]       # loss (m^2), rms (m), <name>, grad_<name>, wall_s
    start: dict[str, float]
    calibrated: dict[str, float]         # the lowest-loss iterate
    metrics: dict[str, dict[str, float]]  # before/after x fit/holdout: rms, correlation
    out: Path | None


@with_float64
def calibrate(scene: Scene, record: str | Path | None = None,
              params=("numerics.alpha",), window: tuple[float, float] | None = None,
              iterations: int = 10, learning_rate: float = 0.25, out: str | Path | None = None,
              progress: bool = True, evaluate: bool = True,
              neighbor_capacity: int | None = None,
              segment: float | None = DEFAULT_SEGMENT,
              ad_mode: str = "auto") -> CalibrationResult:
    """Fit ``params`` (names, or "name=start" strings) of ``scene`` to a probe record by
    ``iterations`` Adam steps on log p (step ``learning_rate`` in log units).

    Writes ``out/calibration.h5`` (default ``runs/<name>_calibration/``; layout in
    :func:`jaxslosh.output.results.write_calibration`), and with ``evaluate`` the full-length
    runs of the
    starting and calibrated scenes (``out/before``, ``out/after``) with RMS error and
    correlation on the fitting window and on the held-out rest of the record, and the PNGs
    ``out/loss.png`` and ``out/probe.png``. ``segment`` (s) truncates the SPH adjoint every
    that many seconds (0 or None: exact; see the module docstring); ``ad_mode`` (SPH:
    "auto", "forward", "reverse") is how the derivative is taken (module docstring; "auto":
    forward mode for up to FORWARD_MODE_MAX_PARAMS parameters). Bad input raises
    :class:`CalibrationError` (or :class:`~jaxslosh.scene.SceneError`,
    :class:`~jaxslosh.output.records.RecordError`) before any compute.
    """
    import optax

    from jaxslosh.output.results import write_calibration

    parsed = [parse_param(p) if isinstance(p, str) else p for p in params]
    names = tuple(n for n, _ in parsed)
    tier = _tier(scene, names)
    if not (isinstance(iterations, int) and iterations >= 0):
        raise CalibrationError(f"--iterations: must be a whole number >= 0, got {iterations}")
    if segment is not None and not (segment >= 0 and math.isfinite(segment)):
        raise CalibrationError(f"--segment: must be >= 0 s (0 = exact adjoint), got {segment}")
    _check_ad_mode(ad_mode)
    if not (learning_rate > 0 and math.isfinite(learning_rate)):
        raise CalibrationError(f"--learning-rate: must be positive, got {learning_rate}")
    start = {}
    for n, s in parsed:
        v = scene_value(scene, n) if s is None else s
        if not v > 0:
            raise CalibrationError(
                f"--param {n}: starts at {v} in the scene; the positive parameterisation "
                f"(log p) needs a positive start, e.g. --param {n}=0.05")
        start[n] = float(v)
    scene = with_values(scene, start)
    record_path = _record_path(scene, record)
    t_rec, eta_rec = load_record(record_path)
    window = _window(scene, window, t_rec)
    _window_points(t_rec, eta_rec, window, window[1])   # enough record points: check now
    out = Path(out) if out is not None else Path("runs") / f"{scene.name}_calibration"
    say = print if progress else (lambda *a, **k: None)

    before = None
    capacity = neighbor_capacity
    if evaluate:
        say(f"{scene.name}: forward run of the starting scene ({_fmt(start)})")
        before = _evaluate(scene, out / "before", (t_rec, eta_rec), window, progress)
        capacity = capacity or before.get("neighbor_capacity")
    misfit = _build_misfit(tier, scene, t_rec, eta_rec, names, window, capacity, segment,
                           ad_mode)

    optimiser = optax.adam(learning_rate)
    u = jnp.log(jnp.asarray([start[n] for n in names], jnp.float64))
    opt_state = optimiser.init(u)
    rows: list[dict] = []
    how = misfit._state.get("ad_mode")
    say(f"calibrating {', '.join(names)} on {window[0]:g}-{window[1]:g} s "
        f"({len(misfit.record_time)} record points), {iterations} Adam steps"
        + (f", {how}-mode derivative" if how else ""))
    for it in range(iterations + 1):
        values = np.exp(np.asarray(u))
        t0 = wallclock.perf_counter()
        loss, grad, info = misfit.value_and_grad(values)
        wall = wallclock.perf_counter() - t0
        if not (np.isfinite(loss) and np.all(np.isfinite(grad))):
            at = _fmt(dict(zip(names, values, strict=True)))
            raise CalibrationError(f"iteration {it}: non-finite misfit or gradient at {at} "
                                   "(the run blew up; lower --learning-rate or start closer)")
        rows.append(dict(loss=loss, rms=math.sqrt(loss), wall_s=wall,
                         **{n: values[i] for i, n in enumerate(names)},
                         **{f"grad_{n}": grad[i] for i, n in enumerate(names)},
                         rebuilds=int(info.get("rebuilds", 0))))
        say(f"  iter {it:3d}  RMS {math.sqrt(loss):.5f} m  "
            + "  ".join(f"{n} {values[i]:.5g} (dL/dp {grad[i]:+.3e})"
                        for i, n in enumerate(names)) + f"  [{wall:.1f} s]")
        if it == iterations:
            break
        updates, opt_state = optimiser.update(jnp.asarray(grad * values), opt_state, u)
        u = optax.apply_updates(u, updates)
        u = _clip(u, names, misfit)
    history = {k: np.asarray([r[k] for r in rows]) for k in rows[0]}
    best = int(np.argmin(history["loss"]))
    calibrated = {n: float(history[n][best]) for n in names}
    say(f"calibrated (lowest misfit, iteration {best}): {_fmt(calibrated)}")
    metrics: dict[str, dict[str, float]] = {}
    after = None
    if evaluate:
        say(f"{scene.name}: forward run of the calibrated scene")
        after = _evaluate(with_values(scene, calibrated), out / "after", (t_rec, eta_rec),
                          window, progress)
        for label, ev in (("before", before), ("after", after)):
            metrics[label] = {k: v for k, v in ev.items()
                              if k not in ("neighbor_capacity", "time", "elevation", "run_dir")}
    result = CalibrationResult(names=names, history=history, start=start,
                               calibrated=calibrated, metrics=metrics, out=out)
    write_calibration(out / "calibration.h5", result, scene, (t_rec, eta_rec), window,
                      dict(optimizer="adam", learning_rate=learning_rate,
                           iterations=iterations, parameterisation="log",
                           adjoint_segment_s=float(segment or 0.0),
                           ad_mode=misfit._state.get("ad_mode", "reverse"),
                           record_file=str(record_path)),
                      runs={label: ev for label, ev in (("before", before), ("after", after))
                            if ev is not None})
    if evaluate:
        from jaxslosh.output.plot import plot_calibration

        for png in plot_calibration(out):
            say(f"wrote {png}")
        for label in ("before", "after"):
            m = metrics[label]
            say(f"  {label:6s} fit RMS {m['fit_rms']:.4f} m r {m['fit_correlation']:.3f} | "
                f"held-out RMS {m['holdout_rms']:.4f} m r {m['holdout_correlation']:.3f}")
    say(f"wrote {out / 'calibration.h5'}")
    return result


def _clip(u, names, misfit: Misfit):
    c_max = misfit._state.get("c_max")
    if c_max is None or "numerics.sound_speed" not in names:
        return u
    i = names.index("numerics.sound_speed")
    return u.at[i].set(jnp.minimum(u[i], math.log(0.999 * c_max)))


def _fmt(values: dict[str, float]) -> str:
    return ", ".join(f"{k} = {v:.5g}" for k, v in values.items())


def _evaluate(scene: Scene, out: Path, record, window, progress: bool) -> dict:
    """Full-length forward run (the driver's; at least to the window's end): its probe series
    (``time``, ``elevation``), ``run_dir``, final ``neighbor_capacity``, and RMS error and
    correlation on the window and on the held-out rest of the record."""
    from jaxslosh.output.records import compare
    from jaxslosh.studies.run import run

    if scene.run.duration < window[1]:
        scene = scene.replace(**{"run.duration": window[1]})
    t_rec, eta_rec = record
    res = run(scene, out, progress=progress, plot=False)
    series = res.elevation[:, _probe_index(scene)]
    fit = compare(res.probe_time, series, t_rec, eta_rec, window[0], window[1])
    held = compare(res.probe_time, series, t_rec, eta_rec, window[1], None)
    info = dict(fit_rms=fit["rms"], fit_correlation=fit["correlation"],
                holdout_rms=held["rms"], holdout_correlation=held["correlation"],
                holdout_points=held["points"], time=res.probe_time, elevation=series,
                run_dir=str(out))
    if "neighbor_capacity" in res.attrs:   # SPH runs (the modal models have no list)
        info["neighbor_capacity"] = int(res.attrs["neighbor_capacity"])
    return info
