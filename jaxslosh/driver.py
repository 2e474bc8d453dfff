"""Running a scene: jitted chunks of ``lax.scan`` over leap-frog steps, Python only between
chunks (progress, neighbour-list overflow recovery, health checks, output).

A chunk is a whole number of output intervals; each output interval is a ``lax.scan`` over
``steps_per_output`` steps (reading the sensors at every step for their peaks) followed by one
measurement (probes, sensors, health, energy budget). After every chunk the host:

1. reads the neighbour-list overflow flag; on overflow it reallocates the list with 20 %
   more capacity from the chunk's starting state and recomputes the chunk (nothing from the
   overflowed chunk is kept);
2. checks health (non-finite values, particles that left the domain, density error > 20 %,
   a particle faster than 0.5 c0) and on failure stops with the step, time, cause and the
   last good checkpoint, keeping everything written so far;
3. appends the chunk's rows to results.h5 and flushes, writes due snapshots, and then, when
   due, the checkpoint (:mod:`jaxslosh.checkpoint`) that :func:`resume` continues from.
"""

from __future__ import annotations

import dataclasses
import math
import time as wallclock
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from jaxslosh.checkpoint import CHECKPOINT_NAME, load_checkpoint, restore_tree, save_checkpoint
from jaxslosh.energy import ENERGY_SERIES, energies
from jaxslosh.forces import SPHParams, pressure_from_density
from jaxslosh.integrate import SPHState, SPHSystem, make_system
from jaxslosh.io import HEALTH_SERIES, ResultsWriter, load_if_complete, load_results
from jaxslosh.probes import make_probes, probe_elevation, sensor_readings
from jaxslosh.scene import Scene, scene_to_toml

__all__ = ["SimulationError", "Simulation", "run", "resume", "make_simulation"]

MAX_DENSITY_ERROR = 0.2   # |rho/rho0 - 1| above this is a blown-up weakly-compressible run
MAX_MACH = 0.5            # |v| / c0 above this: the flow is no longer weakly compressible
# A weakly-compressible flow (density within 20 %) never needs much more than the still
# lattice's neighbour slots; a list that must grow beyond this factor of its first capacity
# means particles are clumping (tensile instability) or the run blew up (NaN positions fill
# single cells): stop instead of growing without bound.
MAX_NEIGHBOR_GROWTH = 2.5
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

    @property
    def track_peaks(self) -> bool:
        """Sensors read at every step, each output interval's peak kept (static)."""
        return self.scene.sensors.peak_every_step and self.sensor_points.shape[0] > 0

    def sensor_pressure(self, state: SPHState, params: SPHParams, motion=None):
        """Pressure (S,) in Pa at the sensors, eq. (17), from all fluid particles."""
        sys = self.system
        motion = sys.motion if motion is None else motion
        p = pressure_from_density(state.density, params)
        return sensor_readings(self.sensor_points, motion, sys.time_of(state.step),
                               state.position, state.density, p, params.h)

    def measure(self, state: SPHState, params: SPHParams, rebuilds=0, motion=None):
        """Probe elevations (P,), sensor pressures (S,) and health scalars of a state.

        Health: max |rho / rho0 - 1|; max |v| (m/s, tank frame) and max |v| / c0; fluid
        particles outside the tank walls (across the wall line), lost (past the first layer
        of wall particles, i.e. through the wall, or out of the computational domain);
        whether every position, velocity and density is finite (1 / 0); the neighbour-list
        rebuilds of the interval; left_domain (out of the cell-list domain: fatal).
        """
        sys = self.system
        volume = sys.fluid_mass / state.density
        elevation = probe_elevation(self.probe_geometry, state.position, volume)
        pressure = self.sensor_pressure(state, params, motion)
        tank = self.scene.tank
        x, z = state.position[:, 0], state.position[:, 1]
        half_x, half_z = 0.5 * sys.spacing[0], 0.5 * sys.spacing[1]
        outside = (x < 0) | (x > tank.length) | (z < 0)
        through = (x < -half_x) | (x > tank.length + half_x) | (z < -half_z)
        if tank.ceiling:
            outside = outside | (z > tank.height)
            through = through | (z > tank.height + half_z)
        in_domain = sys.neighbors.inside(sys.all_positions(state.position))
        finite = (jnp.all(jnp.isfinite(state.position)) & jnp.all(jnp.isfinite(state.velocity))
                  & jnp.all(jnp.isfinite(state.density)))
        max_speed = jnp.sqrt(jnp.max(jnp.sum(state.velocity**2, axis=-1)))
        health = dict(
            max_density_error=jnp.max(jnp.abs(state.density / params.rho0 - 1.0)),
            max_speed=max_speed,
            max_mach=max_speed / params.c0,
            particles_outside=jnp.sum(outside),
            particles_lost=jnp.sum(through | ~in_domain[:sys.n_fluid]),
            finite=finite,
            rebuilds=jnp.asarray(rebuilds),
            left_domain=jnp.sum(~in_domain),
        )
        return elevation, pressure, health

    def rows(self, state: SPHState, params: SPHParams, rebuilds=0, peak=None):
        """One output row: results.h5 dataset name -> value (see :mod:`jaxslosh.io`).
        ``peak`` is (peak pressure (S,), its step (S,)) over the interval (default: now); the
        host turns "sensors/peak_step" into "sensors/peak_time" (s, exact in float64)."""
        elevation, pressure, health = self.measure(state, params, rebuilds)
        out = {"probes/elevation": elevation, "sensors/pressure": pressure,
               **{f"health/{k}": health[k] for k in HEALTH_SERIES},
               "left_domain": health["left_domain"]}
        if self.track_peaks:
            if peak is None:
                peak = (pressure, jnp.broadcast_to(state.step, pressure.shape))
            out["sensors/peak_pressure"], out["sensors/peak_step"] = peak
        if state.energy is not None:
            sys = self.system
            kinetic, potential, compression = energies(
                sys.motion, sys.time_of(state.step), state.position, state.velocity,
                state.density, sys.fluid_mass, params)
            tally = state.energy
            out.update({"energy/kinetic": kinetic, "energy/potential": potential,
                        "energy/compression": compression, "energy/tank_work": tally.tank_work,
                        "energy/dissipation": tally.dissipation,
                        "energy/pressure_work": tally.pressure_work})
        return out

    def advance_output(self, state: SPHState, nbrs, params: SPHParams):
        """Advance one output interval and measure: (state, nbrs, rows). With
        :attr:`track_peaks` the sensors are read at every step.

        The steps are those of :meth:`SPHSystem.step` (the list is rebuilt at a step's drifted
        positions when some particle has moved more than skin / 2), looped so that the list
        is loop-invariant between rebuilds: an inner ``while_loop`` steps with a fixed list
        until the next step needs a rebuild, then that step rebuilds it. (A ``lax.cond`` on
        the list at every step made XLA copy the list at every step: +0.9 ms per step at
        dx = 0.01.) Forward only; :mod:`jaxslosh.calibration` differentiates ``lax.scan``
        over :meth:`SPHSystem.step`, which gives the same steps."""
        sys = self.system
        n = sys.steps_per_output
        n_sensors = self.sensor_points.shape[0]

        def record(s, peak, peak_step):
            if not self.track_peaks:
                return peak, peak_step
            p = self.sensor_pressure(s, params)
            higher = p > peak
            return jnp.where(higher, p, peak), jnp.where(higher, s.step, peak_step)

        def stale(s, nb):
            return sys.neighbors.needs_rebuild(sys.all_positions(sys.drift(s)[1]), nb)

        def steps_with(nb, carry):
            """Steps with the list ``nb`` until the interval ends or it goes stale."""
            def go_on(c):
                return (c[1] < n) & ~stale(c[0], nb)

            def one(c):
                s, k, peak, peak_step = c
                v_half, position = sys.drift(s)
                s = sys.complete(s, v_half, position, nb, params)
                return (s, k + 1, *record(s, peak, peak_step))
            return jax.lax.while_loop(go_on, one, carry)

        def rebuild_step(c):
            s, nb, k, rebuilds, peak, peak_step = c
            v_half, position = sys.drift(s)
            nb = sys.neighbors.rebuild(sys.all_positions(position), nb)
            s = sys.complete(s, v_half, position, nb, params)
            return (s, nb, k + 1, rebuilds + 1, *record(s, peak, peak_step))

        def stretch(c):
            s, nb, k, rebuilds, peak, peak_step = c
            s, k, peak, peak_step = steps_with(nb, (s, k, peak, peak_step))
            c = (s, nb, k, rebuilds, peak, peak_step)
            return jax.lax.cond(k < n, rebuild_step, lambda c: c, c)

        init = (state, nbrs, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32),
                jnp.full((n_sensors,), -jnp.inf, sys.dtype), jnp.zeros((n_sensors,), jnp.int32))
        state, nbrs, _, rebuilds, peak, peak_step = jax.lax.while_loop(
            lambda c: c[2] < n, stretch, init)
        return state, nbrs, self.rows(state, params, rebuilds, (peak, peak_step))

    def chunk(self, state: SPHState, nbrs, params: SPHParams, n_outputs: int | None = None):
        """Advance ``n_outputs`` output intervals (default: one chunk); returns
        (state, nbrs, rows: dataset name -> (n, ...) array)."""
        n = self.outputs_per_chunk if n_outputs is None else n_outputs

        def body(carry, _):
            s, nb = carry
            s, nb, rows = self.advance_output(s, nb, params)
            return (s, nb), rows

        (state, nbrs), rows = jax.lax.scan(body, (state, nbrs), None, length=n)
        return state, nbrs, rows

    def series_shapes(self) -> dict[str, tuple[int, ...]]:
        """The time series of a run of this simulation: dataset name -> row shape."""
        p, s = len(self.scene.probes.x), int(self.sensor_points.shape[0])
        shapes = {"probes/elevation": (p,), "sensors/pressure": (s,)}
        if self.track_peaks:
            shapes.update({"sensors/peak_pressure": (s,), "sensors/peak_time": (s,)})
        shapes.update({f"health/{k}": () for k in HEALTH_SERIES})
        if self.system.energy_budget:
            shapes.update({f"energy/{k}": () for k in ENERGY_SERIES})
        return shapes


def snapshot_every(scene: Scene, n_outputs: int) -> int:
    """Output intervals between particle snapshots (``n_outputs``: start and end only)."""
    run = scene.run
    return (int(round(run.snapshot_interval / run.output_interval)) if run.snapshot_interval
            else n_outputs)


def checkpoint_every(scene: Scene, n_outputs: int) -> int:
    """Output intervals between checkpoints (0: none; default: every chunk)."""
    run = scene.run
    if run.checkpoint_interval is None:
        return _chunk_outputs(scene, n_outputs)
    return int(round(run.checkpoint_interval / run.output_interval))


def _chunk_outputs(scene: Scene, n_outputs: int) -> int:
    run = scene.run
    base = math.gcd(n_outputs, snapshot_every(scene, n_outputs))
    if run.checkpoint_interval:
        base = math.gcd(base, int(round(run.checkpoint_interval / run.output_interval)))
    limit = max(1, int(MAX_CHUNK_SECONDS / run.output_interval + 1e-9))
    best = 1
    for c in range(1, base + 1):
        if base % c == 0 and c <= limit:
            best = c
    return best


def make_simulation(scene: Scene, energy_budget: bool | None = None) -> Simulation:
    """Build the system, probes and chunking of a scene (no compute yet). ``energy_budget``
    overrides the scene's run.energy_budget."""
    system = make_system(scene, energy_budget)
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
                     "numerics.sound_speed (or lower numerics.mach) or lower numerics.cfl)")
        elif health["max_mach"][i] > MAX_MACH:
            cause = (f"a particle moves at {health['max_mach'][i]:.2f} c0 "
                     f"({health['max_speed'][i]:.3g} m/s), above {MAX_MACH} c0 (weak "
                     "compressibility lost: raise numerics.sound_speed or lower numerics.mach)")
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
    whose ``status`` attribute says why, and ``out/checkpoint.h5`` holds the last good state.
    An SPH run writes ``out/checkpoint.h5`` every run.checkpoint_interval; :func:`resume`
    continues a run that was killed. ``neighbor_capacity`` fixes the initial neighbour slots
    per particle (default automatic; a small value exercises the overflow recovery).
    """
    from jaxslosh.modal import choose_model, run_modal
    from jaxslosh.records import check_record

    check_record(scene)   # a missing or malformed record fails now, not after the run
    choice = None
    if scene.model == "auto":
        choice = choose_model(scene)
        if progress:
            print(f"{scene.name}: model = auto chose {choice['reason']}")
    model = scene.model if choice is None else choice["model"]
    if model in ("linear", "second_order"):
        return run_modal(scene, out, progress=progress, plot=plot, choice=choice)
    out = Path(out) if out is not None else Path("runs") / scene.name
    extra = {}
    if choice is not None:
        extra = dict(model="sph", model_requested="auto", model_reason=choice["reason"])
    return _run_sph(make_simulation(scene), out, progress, plot, neighbor_capacity, extra)


def resume(out: str | Path, progress: bool = True, plot: bool = True):
    """Continue the SPH run in ``out`` from its last checkpoint (``jaxslosh run --resume``).

    The scene is the one stored in the checkpoint; results.h5 is cut back to the
    checkpoint's rows and snapshots (rows written after it are recomputed, so none is lost or
    repeated) and the run goes on exactly as if it had not stopped: same chunks, same
    neighbour-list rebuilds, the same probe series to the last bit. A completed run is
    returned as it is. Raises FileNotFoundError without a checkpoint.
    """
    from jaxslosh.scene import scene_from_toml

    out = Path(out)
    ckpt = load_checkpoint(out)
    scene = scene_from_toml(ckpt.attrs["config_toml"], source=ckpt.attrs.get("scene_source")
                            or None)
    done = load_if_complete(out, scene)
    if done is not None:
        print(f"{out}: the run already completed; nothing to resume")
        return done
    extra = {k: ckpt.attrs[k] for k in ("model_requested", "model_reason") if k in ckpt.attrs}
    return _run_sph(make_simulation(scene), out, progress, plot, None, extra, ckpt)


class _Series:
    """Every output row of a run so far (host copy), for the checkpoint."""

    def __init__(self, rows: dict[str, np.ndarray] | None = None):
        self.rows = {k: [np.asarray(v)] for k, v in (rows or {}).items()}

    def append(self, time, rows: dict[str, np.ndarray]) -> None:
        self.rows.setdefault("time", []).append(np.asarray(time, float))
        for k, v in rows.items():
            self.rows.setdefault(k, []).append(np.asarray(v, float))

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.concatenate(v) for k, v in self.rows.items()}


def _with_residual(sim: Simulation, rows: dict, first: dict) -> dict:
    """Complete output rows on the host: sensors/peak_time (s) from the peak's step, and
    energy/residual and energy/integration_error (:mod:`jaxslosh.energy`) given the run's
    first row."""
    if "sensors/peak_step" in rows:
        rows["sensors/peak_time"] = np.asarray(rows.pop("sensors/peak_step"), float) * \
            sim.system.dt
    if not sim.system.energy_budget:
        return rows
    at = lambda r, k: np.asarray(r[f"energy/{k}"], float)  # noqa: E731
    start = lambda k: float(np.ravel(at(first, k))[0])  # noqa: E731
    mechanical = (at(rows, "kinetic") + at(rows, "potential")
                  - start("kinetic") - start("potential"))
    balance = mechanical - at(rows, "tank_work") + at(rows, "dissipation")
    rows["energy/residual"] = balance + at(rows, "compression") - start("compression")
    rows["energy/integration_error"] = balance - at(rows, "pressure_work")
    return rows


def _run_sph(sim: Simulation, out: Path, progress: bool, plot: bool, neighbor_capacity,
             extra: dict, ckpt=None):
    scene, sys = sim.scene, sim.system
    params = sys.params
    attrs = {**_attrs(sim), **extra}
    shapes = sim.series_shapes()
    wanted = set(shapes) | {"sensors/peak_step"}      # device rows that go to results.h5
    ckpt_path = out / CHECKPOINT_NAME
    rows_fn = jax.jit(sim.rows)
    chunk_fn = jax.jit(sim.chunk)
    t_start = wallclock.perf_counter()
    if ckpt is None:
        writer = ResultsWriter(out / "results.h5", attrs, scene.probes.x,
                               np.asarray(scene.sensors.positions).reshape(-1, 2),
                               sys.wall_position, series=shapes)
        wall_before, reallocations, resumes = 0.0, 0, 0
    else:
        writer, state, nbrs = _restore(sim, out, ckpt, attrs, shapes, progress)
        wall_before = float(ckpt.attrs["wall_time_s"])
        reallocations = int(ckpt.attrs["reallocations"])
        resumes = int(ckpt.attrs.get("resumes", 0)) + 1
    ckpt_every = checkpoint_every(scene, sim.n_outputs)
    last_good = None
    try:
        if ckpt is None:
            start_positions = sys.all_positions(sys.initial_position)
            nbrs = sys.neighbors.allocate(start_positions, neighbor_capacity,
                                          exact=neighbor_capacity is not None)
            while bool(nbrs.did_buffer_overflow):
                nbrs = sys.neighbors.allocate(start_positions, _grown(nbrs))
                reallocations += 1
            state, nbrs = sys.init(params, nbrs)
            first = jax.device_get(rows_fn(state, params))
            first = _with_residual(sim, {k: np.asarray(v)[None] for k, v in first.items()
                                         if k in wanted}, {k: np.asarray(v) for k, v in
                                                           first.items()})
            writer.append([0.0], first)
            series = _Series()
            series.append([0.0], first)
            _write_snapshot(writer, sys, state, params)
            done = 0
        else:
            series = _Series(ckpt.series)
            done = int(ckpt.attrs["outputs_done"])
        first = {k: v[:1] for k, v in series.arrays().items()}

        def save(done: int) -> str:
            save_checkpoint(ckpt_path, state, nbrs, series.arrays(), **attrs,
                            outputs_done=done, n_rows=done + 1, n_snapshots=writer.n_snapshots,
                            step=int(state.step), time=float(state.step) * sys.dt,
                            reallocations=reallocations, resumes=resumes,
                            wall_time_s=wall_before + wallclock.perf_counter() - t_start,
                            neighbor_capacity=int(nbrs.max_occupancy),
                            cell_list_capacity=int(nbrs.cell_list_capacity or 0))
            return f"{ckpt_path} (t = {float(state.step) * sys.dt:.4g} s)"

        if ckpt_every and ckpt is None:
            last_good = save(0)
        elif ckpt is not None:
            last_good = f"{ckpt_path} (t = {ckpt.time:.4g} s)"
        snap_every = snapshot_every(scene, sim.n_outputs)
        bar = tqdm(total=scene.run.duration, initial=done * scene.run.output_interval,
                   disable=not progress, unit="s",
                   bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s simulated "
                              "[{elapsed}<{remaining}{postfix}]", desc=scene.name)
        done_at_start = done
        base_capacity = int(nbrs.max_occupancy)
        while done < sim.n_outputs:
            new_state, new_nbrs, meas = chunk_fn(state, nbrs, params)
            if bool(new_nbrs.did_buffer_overflow):
                step0 = int(state.step)
                if _grown(nbrs) > MAX_NEIGHBOR_GROWTH * base_capacity:
                    where = (f"; the last good checkpoint is {last_good}" if last_good else "")
                    raise SimulationError(clumping_message(
                        base_capacity, nbrs, step0, sys.dt,
                        step0 + sim.outputs_per_chunk * sys.steps_per_output) + where)
                nbrs = sys.neighbors.allocate(sys.all_positions(state.position), _grown(nbrs))
                reallocations += 1
                bar.write(f"neighbour list overflow at t = {sys.time_of(state.step):.3f} s: "
                          f"reallocated with {nbrs.max_occupancy} slots, recomputing chunk")
                continue
            meas = jax.device_get(meas)
            n = meas["probes/elevation"].shape[0]
            steps = int(state.step) + sys.steps_per_output * (np.arange(n) + 1)
            times = steps * sys.dt
            health = {k.removeprefix("health/"): v for k, v in meas.items()}
            failure = _health_failure(health, times, steps)
            keep = n if failure is None else failure[0] + 1   # up to the first bad sample
            rows = _with_residual(sim, {k: v[:keep] for k, v in meas.items() if k in wanted},
                                  first)
            writer.append(times[:keep], rows)
            if failure:
                where = (f"; the last good checkpoint is {last_good}" if last_good else "")
                raise SimulationError(failure[1] + where)
            series.append(times, rows)
            state, nbrs = new_state, new_nbrs
            done += n
            if done % snap_every == 0 or done == sim.n_outputs:
                _write_snapshot(writer, sys, state, params)
            if ckpt_every and (done % ckpt_every == 0 or done == sim.n_outputs):
                last_good = save(done)
            elapsed = wallclock.perf_counter() - t_start
            bar.update(n * scene.run.output_interval)
            rate = (done - done_at_start) * scene.run.output_interval / elapsed
            bar.set_postfix_str(f"{rate:.3f} sim s/s")
        bar.close()
        wall = wall_before + wallclock.perf_counter() - t_start
        arrays = series.arrays()
        summary = dict(wall_time_s=wall, steps=int(state.step),
                       neighbor_capacity=int(nbrs.max_occupancy),
                       neighbor_reallocations=reallocations, resumes=resumes,
                       max_density_error=float(np.max(arrays["health/max_density_error"])),
                       max_mach=float(np.max(arrays["health/max_mach"])),
                       max_particles_outside=int(np.max(arrays["health/particles_outside"])),
                       max_particles_lost=int(np.max(arrays["health/particles_lost"])),
                       final_particles_lost=int(arrays["health/particles_lost"][-1]))
        if sim.track_peaks:
            peak = arrays["sensors/peak_pressure"]
            k = np.argmax(peak, axis=0)
            cols = np.arange(peak.shape[1])
            summary.update(peak_pressure=peak[k, cols],
                           peak_pressure_time=arrays["sensors/peak_time"][k, cols])
        if sys.energy_budget:
            summary.update(energy_max_abs_residual=float(np.max(np.abs(
                arrays["energy/residual"]))), energy_tank_work=float(
                arrays["energy/tank_work"][-1]), energy_dissipation=float(
                arrays["energy/dissipation"][-1]))
        writer.set_attrs(**summary)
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


def _restore(sim: Simulation, out: Path, ckpt, attrs: dict, shapes: dict, progress: bool):
    """(writer, state, nbrs) of a run continued from ``ckpt``."""
    sys = sim.system
    n_rows, n_snapshots = int(ckpt.attrs["n_rows"]), int(ckpt.attrs["n_snapshots"])
    results = out / "results.h5"
    try:
        writer = ResultsWriter.reopen(results, n_rows, n_snapshots)
    except (OSError, KeyError) as exc:
        if progress:
            print(f"{results} could not be continued ({exc}); rebuilding its series from the "
                  "checkpoint (its particle snapshots are lost, the next ones are written)")
        writer = ResultsWriter(results, attrs, sim.scene.probes.x,
                               np.asarray(sim.scene.sensors.positions).reshape(-1, 2),
                               sys.wall_position, series=shapes)
        writer.append(ckpt.series["time"], {k: v for k, v in ckpt.series.items()
                                            if k in shapes})
    position = jnp.asarray(ckpt.state["position"], sys.dtype)
    nbrs = sys.neighbors.allocate(sys.all_positions(position),
                                  int(ckpt.attrs["neighbor_capacity"]), exact=True)
    cells = int(ckpt.attrs["cell_list_capacity"]) or None
    nbrs = dataclasses.replace(nbrs, cell_list_capacity=cells,
                               error=type(nbrs.error)(jnp.zeros_like(nbrs.error.code)))
    idx, reference = restore_tree((nbrs.idx, nbrs.reference_position), ckpt.neighbors)
    nbrs = dataclasses.replace(nbrs, idx=idx, reference_position=reference)
    template = jax.eval_shape(lambda nb: sys.init(sys.params, nb)[0], nbrs)
    state = restore_tree(template, ckpt.state)
    if progress:
        print(f"{sim.scene.name}: resuming from {ckpt.path} at t = {ckpt.time:.4g} s "
              f"(step {int(ckpt.attrs['step'])})")
    return writer, state, nbrs


def clumping_message(base_capacity: int, nbrs, step0: int, dt: float, step1: int) -> str:
    """The failure message of a neighbour list that would outgrow MAX_NEIGHBOR_GROWTH."""
    return (f"step {step0}, t = {step0 * dt:.4f} s (in the chunk to t = {step1 * dt:.4f} s): "
            f"the neighbour list needs more than {nbrs.max_occupancy} slots per particle, "
            f"over {MAX_NEIGHBOR_GROWTH:g}x its first {base_capacity}: particles are clumping "
            "(tensile instability) or the run blew up (lower numerics.cfl, raise "
            "numerics.alpha or numerics.sound_speed)")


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
