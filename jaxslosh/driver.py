"""Running a scene: jitted chunks of ``lax.scan`` over leap-frog steps, Python only between
chunks (progress, neighbour-list overflow recovery, health checks, output).

A chunk is a whole number of output intervals; each output interval is a ``lax.scan`` over
``steps_per_output`` steps followed by one measurement (probes, sensors, health). After every
chunk the host:

1. reads the neighbour-list overflow flag; on overflow it reallocates the list with 20 %
   more capacity from the chunk's starting state and recomputes the chunk (nothing from the
   overflowed chunk is kept);
2. checks health (non-finite values, particles that left the domain, density error > 20 %)
   and on failure stops with the step, time and cause, keeping everything written so far;
3. appends the chunk's rows to results.h5 and flushes, and writes due snapshots.
"""

from __future__ import annotations

import math
import time as wallclock
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from jaxslosh.forces import SPHParams, pressure_from_density
from jaxslosh.integrate import SPHState, SPHSystem, make_system
from jaxslosh.io import HEALTH_SERIES, ResultsWriter, load_results
from jaxslosh.probes import make_probes, probe_elevation, sensor_readings
from jaxslosh.scene import Scene, scene_to_toml

__all__ = ["SimulationError", "Simulation", "run", "make_simulation"]

MAX_DENSITY_ERROR = 0.2   # |rho/rho0 - 1| above this is a blown-up weakly-compressible run
MAX_CHUNK_SECONDS = 1.0   # simulated seconds per jitted chunk (progress and flush cadence)


class SimulationError(RuntimeError):
    """A run that went bad; the message says the step, the time and the cause."""


@dataclass(frozen=True)
class Simulation:
    """A scene's system plus its jitted chunk function (see :func:`make_simulation`)."""

    scene: Scene
    system: SPHSystem
    probe_geometry: object
    sensor_points: jax.Array
    outputs_per_chunk: int
    n_outputs: int

    def measure(self, state: SPHState, params: SPHParams, rebuilds=0, motion=None):
        """Probe elevations (P,), sensor pressures (S,) and health scalars of a state."""
        sys = self.system
        motion = sys.motion if motion is None else motion
        volume = sys.fluid_mass / state.density
        elevation = probe_elevation(self.probe_geometry, state.position, volume)
        p = pressure_from_density(state.density, params)
        pressure = sensor_readings(self.sensor_points, motion, sys.time_of(state.step),
                                   state.position, state.density, p, params.h)
        tank = self.scene.tank
        x, z = state.position[:, 0], state.position[:, 1]
        outside = (x < 0) | (x > tank.length) | (z < 0)
        if tank.ceiling:
            outside = outside | (z > tank.height)
        in_domain = sys.neighbors.inside(sys.all_positions(state.position))
        finite = (jnp.all(jnp.isfinite(state.position)) & jnp.all(jnp.isfinite(state.velocity))
                  & jnp.all(jnp.isfinite(state.density)))
        health = dict(
            max_density_error=jnp.max(jnp.abs(state.density / params.rho0 - 1.0)),
            max_speed=jnp.sqrt(jnp.max(jnp.sum(state.velocity**2, axis=-1))),
            particles_outside=jnp.sum(outside),
            rebuilds=jnp.asarray(rebuilds),
            left_domain=jnp.sum(~in_domain),
            finite=finite,
        )
        return elevation, pressure, health

    def advance_output(self, state: SPHState, nbrs, params: SPHParams):
        """Advance one output interval (a scan over steps) and measure."""

        def body(carry, _):
            s, nb, count = carry
            s2, nb2 = self.system.step(s, nb, params)
            rebuilt = jnp.any(nb2.reference_position != nb.reference_position)
            return (s2, nb2, count + rebuilt.astype(jnp.int32)), None

        (state, nbrs, rebuilds), _ = jax.lax.scan(
            body, (state, nbrs, jnp.zeros((), jnp.int32)), None,
            length=self.system.steps_per_output)
        return state, nbrs, self.measure(state, params, rebuilds)

    def chunk(self, state: SPHState, nbrs, params: SPHParams, n_outputs: int | None = None):
        """Advance ``n_outputs`` output intervals (default: one chunk); returns
        (state, nbrs, (elevation (n, P), pressure (n, S), health dict of (n,)))."""
        n = self.outputs_per_chunk if n_outputs is None else n_outputs

        def body(carry, _):
            s, nb = carry
            s, nb, meas = self.advance_output(s, nb, params)
            return (s, nb), meas

        (state, nbrs), meas = jax.lax.scan(body, (state, nbrs), None, length=n)
        return state, nbrs, meas


def snapshot_every(scene: Scene, n_outputs: int) -> int:
    """Output intervals between particle snapshots (``n_outputs``: start and end only)."""
    run = scene.run
    return (int(round(run.snapshot_interval / run.output_interval)) if run.snapshot_interval
            else n_outputs)


def _chunk_outputs(scene: Scene, n_outputs: int) -> int:
    run = scene.run
    base = math.gcd(n_outputs, snapshot_every(scene, n_outputs))
    limit = max(1, int(MAX_CHUNK_SECONDS / run.output_interval + 1e-9))
    best = 1
    for c in range(1, base + 1):
        if base % c == 0 and c <= limit:
            best = c
    return best


def make_simulation(scene: Scene) -> Simulation:
    """Build the system, probes and chunking of a scene (no compute yet)."""
    system = make_system(scene)
    n_outputs = int(round(scene.run.duration / scene.run.output_interval))
    geom = make_probes(scene.probes.x, scene.tank.length, scene.tank.height, scene.fluid.depth,
                       scene.numerics.dx, scene.smoothing_length)
    sensors = jnp.asarray(np.asarray(scene.sensors.positions, float).reshape(-1, 2),
                          system.dtype)
    return Simulation(scene=scene, system=system, probe_geometry=geom, sensor_points=sensors,
                      outputs_per_chunk=_chunk_outputs(scene, n_outputs), n_outputs=n_outputs)


def _attrs(sim: Simulation) -> dict:
    from jaxslosh import __version__

    sc, sy = sim.scene, sim.system
    return dict(config_toml=scene_to_toml(sc), jaxslosh_version=__version__, model=sc.model,
                name=sc.name, dt=sy.dt, h=sc.smoothing_length, sound_speed=sc.sound_speed,
                omega1=sc.omega1, n_fluid=sy.n_fluid, n_wall=sy.n_wall,
                spacing=np.asarray(sy.spacing), dtype=sc.numerics.dtype,
                steps_per_output=sy.steps_per_output, scene_source=sc.source or "")


def _health_failure(health: dict, times: np.ndarray, steps: np.ndarray
                    ) -> tuple[int, str] | None:
    """(index of the first bad sample, message) or None."""
    for i in range(len(times)):
        cause = None
        if not bool(health["finite"][i]):
            cause = "non-finite position, velocity or density (the run blew up)"
        elif health["left_domain"][i] > 0:
            cause = (f"{int(health['left_domain'][i])} particles left the computational "
                     "domain (escaped through a wall or far above the tank)")
        elif health["max_density_error"][i] > MAX_DENSITY_ERROR:
            cause = (f"density error {health['max_density_error'][i]:.1%} exceeds "
                     f"{MAX_DENSITY_ERROR:.0%} (weak compressibility lost: raise "
                     "numerics.sound_speed or lower numerics.cfl)")
        if cause:
            return i, f"step {int(steps[i])}, t = {times[i]:.4f} s: {cause}"
    return None


def run(scene: Scene, out: str | Path | None = None, progress: bool = True,
        plot: bool = True, neighbor_capacity: int | None = None):
    """Run a scene with its model and write ``out/results.h5`` (default ``runs/<name>/``) and
    its plot ``out/probes.png``.

    ``scene.model`` is "sph", "linear", "second_order" (:mod:`jaxslosh.modal`) or "auto" (the
    cheapest adequate one, chosen by :func:`jaxslosh.modal.choose_model` from the linear
    solution; the choice and its reason are printed and stored as attributes ``model`` and
    ``model_reason``). Returns the :class:`~jaxslosh.io.Results`. Raises
    :class:`SimulationError` if an SPH run goes bad; what was written before stays in the file,
    whose ``status`` attribute says why. ``neighbor_capacity`` fixes the initial neighbour
    slots per particle (default automatic; a small value exercises the overflow recovery).
    """
    from jaxslosh.modal import choose_model, run_modal

    choice = None
    if scene.model == "auto":
        choice = choose_model(scene)
        if progress:
            print(f"{scene.name}: model = auto chose {choice['reason']}")
    model = scene.model if choice is None else choice["model"]
    if model in ("linear", "second_order"):
        return run_modal(scene, out, progress=progress, plot=plot, choice=choice)
    return _run_sph(scene, out, progress, plot, neighbor_capacity, choice)


def _run_sph(scene: Scene, out, progress: bool, plot: bool, neighbor_capacity, choice):
    out = Path(out) if out is not None else Path("runs") / scene.name
    sim = make_simulation(scene)
    sys = sim.system
    params = sys.params
    attrs = _attrs(sim)
    if choice is not None:
        attrs.update(model="sph", model_requested="auto", model_reason=choice["reason"])
    writer = ResultsWriter(out / "results.h5", attrs, scene.probes.x,
                           np.asarray(scene.sensors.positions).reshape(-1, 2), sys.wall_position)
    chunk_fn = jax.jit(sim.chunk)
    measure_fn = jax.jit(sim.measure)
    t_start = wallclock.perf_counter()
    try:
        reallocations = 0
        start_positions = sys.all_positions(sys.initial_position)
        nbrs = sys.neighbors.allocate(start_positions, neighbor_capacity,
                                      exact=neighbor_capacity is not None)
        while bool(nbrs.did_buffer_overflow):
            nbrs = sys.neighbors.allocate(start_positions, _grown(nbrs))
            reallocations += 1
        state, nbrs = sys.init(params, nbrs)
        elev, pres, health = jax.device_get(measure_fn(state, params))
        writer.append([0.0], {"probes/elevation": elev[None], "sensors/pressure": pres[None],
                              **{f"health/{k}": np.asarray(health[k])[None]
                                 for k in HEALTH_SERIES}})
        _write_snapshot(writer, sys, state, params)
        snap_every = snapshot_every(scene, sim.n_outputs)
        done = 0
        bar = tqdm(total=scene.run.duration, disable=not progress, unit="s",
                   bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s simulated "
                              "[{elapsed}<{remaining}{postfix}]", desc=scene.name)
        while done < sim.n_outputs:
            new_state, new_nbrs, meas = chunk_fn(state, nbrs, params)
            if bool(new_nbrs.did_buffer_overflow):
                nbrs = sys.neighbors.allocate(sys.all_positions(state.position), _grown(nbrs))
                reallocations += 1
                bar.write(f"neighbour list overflow at t = {sys.time_of(state.step):.3f} s: "
                          f"reallocated with {nbrs.max_occupancy} slots, recomputing chunk")
                continue
            elev, pres, health = jax.device_get(meas)
            n = elev.shape[0]
            steps = int(state.step) + sys.steps_per_output * (np.arange(n) + 1)
            times = steps * sys.dt
            failure = _health_failure(health, times, steps)
            keep = n if failure is None else failure[0] + 1   # up to the first bad sample
            writer.append(times[:keep], {
                "probes/elevation": elev[:keep], "sensors/pressure": pres[:keep],
                **{f"health/{k}": health[k][:keep] for k in HEALTH_SERIES}})
            if failure:
                raise SimulationError(failure[1])
            state, nbrs = new_state, new_nbrs
            done += n
            if done % snap_every == 0 or done == sim.n_outputs:
                _write_snapshot(writer, sys, state, params)
            elapsed = wallclock.perf_counter() - t_start
            bar.update(n * scene.run.output_interval)
            bar.set_postfix_str(f"{done * scene.run.output_interval / elapsed:.3f} sim s/s")
        bar.close()
        wall = wallclock.perf_counter() - t_start
        writer.set_attrs(wall_time_s=wall, steps=int(state.step),
                         neighbor_capacity=int(nbrs.max_occupancy),
                         neighbor_reallocations=reallocations)
        writer.close("completed")
    except SimulationError as exc:
        writer.close(f"failed: {exc}")
        raise
    except BaseException as exc:  # KeyboardInterrupt included: keep what was written
        writer.close(f"failed: {type(exc).__name__}: {exc}")
        raise
    if plot:
        from jaxslosh.plot import plot_results

        plot_results(out, record=None)
    return load_results(out)


def _grown(nbrs) -> int:
    """Capacity after an overflow: 20 % more slots than the list that overflowed (the list
    starts at 1.1 x the occupancy of the still lattice; every slot costs force work at every
    step, so the growth is kept small)."""
    return int(math.ceil(nbrs.max_occupancy * 1.2))


def _write_snapshot(writer: ResultsWriter, sys: SPHSystem, state: SPHState, params) -> None:
    s = jax.device_get(state)
    writer.snapshot(float(s.step) * sys.dt, int(s.step), position=s.position,
                    velocity=s.velocity, density=s.density,
                    pressure=np.asarray(pressure_from_density(state.density, params)))
