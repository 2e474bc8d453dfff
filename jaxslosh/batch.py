"""Batches of cases (sweeps): many cases of one scene run as one ``jit(vmap(...))`` batch.

A scene's ``[sweep]`` table (:class:`jaxslosh.scene.Sweep`) lists values of scalar scene keys;
:func:`sweep` runs every case and writes one ``results.h5`` with a leading case axis.

**Groups.** Cases that differ only in *traced* values share one compiled program and run as
one batch: the motion (surge and pitch amplitude, frequency, phase), the artificial viscosity
(``numerics.alpha``, ``numerics.beta``) and the sound speed when ``numerics.dt`` is fixed
(otherwise it changes the time step, which is part of the program). Any other difference
(``numerics.dx``, ``fluid.depth``, the tank, the probes, the rotation centre, ...) changes the
particle layout or the traced program: such cases are split into groups, each batched, run one
after another (the split is printed and stored as ``cases/group``).

**Neighbour lists.** A batch holds one list per case with a single capacity (the most crowded
case's), rebuilt for all cases at once when any particle of any case has moved more than
skin / 2 (:meth:`jaxslosh.neighbors.NeighborSearch.update_batch`). Overflow of any case
reallocates the whole batch from the chunk's starting state and recomputes the chunk.

**Memory.** A group larger than ``[sweep] batch_size`` (default: what fits in a quarter of the
free memory, from the neighbour-list size) runs in several batches.

**Devices.** The case axis is sharded over ``devices`` (default: all of ``jax.devices()``,
which after ``jax.distributed.initialize()`` spans every host) with a ``NamedSharding``; the
batch is padded to a multiple of the device count with copies whose output is discarded.

**Failures.** A case that goes bad (non-finite values, particles leaving the domain, density
error above 20 %) keeps its rows up to the bad sample, gets ``cases/status = "failed: step N,
t = T s: cause"``, and is replaced in the batch by a copy of a healthy case whose output is
discarded; the other cases go on. :func:`sweep` then raises :class:`SweepError` naming the
failed cases, after everything else is written.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import time as wallclock
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from jaxslosh.driver import (
    MAX_NEIGHBOR_GROWTH,
    Simulation,
    _grown,
    _health_failure,
    clumping_message,
    make_simulation,
    snapshot_every,
)
from jaxslosh.forces import pressure_from_density
from jaxslosh.integrate import make_params
from jaxslosh.io import HEALTH_SERIES, SweepWriter, load_results
from jaxslosh.motion import make_motion
from jaxslosh.particles import initial_fluid
from jaxslosh.scene import Scene, SceneError, SweepCase, scene_to_dict, sweep_cases

__all__ = ["SweepError", "sweep", "group_cases", "BatchRun", "make_batch", "batch_layout",
           "plan_calls",
           "TRACED_KEYS"]

# Scene keys whose values are traced arrays in the compiled step: cases differing only in
# these (and in nothing that changes dt) share one program and one batch.
TRACED_KEYS = {
    "name": None,
    "surge": ("amplitude", "period", "frequency", "frequency_ratio", "phase_deg"),
    "pitch": ("amplitude_deg", "period", "frequency", "frequency_ratio", "phase_deg"),
    "numerics": ("alpha", "beta", "mach", "sound_speed"),
}


class SweepError(RuntimeError):
    """Some cases of a sweep went bad; the others completed. The message names each."""


def _signature(case: SweepCase) -> tuple:
    """What must be equal for cases to share one batch: the scene less its traced values,
    plus the time step they lead to."""
    from jaxslosh.integrate import default_time_step

    data = scene_to_dict(case.scene)
    for sec, keys in TRACED_KEYS.items():
        if keys is None:
            data.pop(sec, None)
        elif sec in data:
            data[sec] = {k: v for k, v in data[sec].items() if k not in keys}
    dt = default_time_step(case.scene) if case.scene.model == "sph" else None
    return repr(sorted(data.items())), dt


def group_cases(cases: list[SweepCase]) -> list[list[SweepCase]]:
    """Split cases into groups that can share one compiled batch (first-seen order)."""
    groups: dict[tuple, list[SweepCase]] = {}
    for c in cases:
        groups.setdefault(_signature(c), []).append(c)
    return list(groups.values())


# --------------------------------------------------------------------------------------------
# The batched program
# --------------------------------------------------------------------------------------------


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *trees)


@dataclass(frozen=True)
class BatchRun:
    """A batch of cases of one group: the shared :class:`Simulation` (static layout) and the
    per-case traced inputs, each with a leading case axis."""

    simulation: Simulation
    cases: tuple[SweepCase, ...]
    params: object            # SPHParams, leaves (C,)
    motion: object            # Motion, leaves (C,)
    initial_velocity: jax.Array   # (C, Nf, 2)

    # The methods below are pure functions of their arguments (the per-case inputs are
    # passed explicitly, so that jit sees them as sharded arguments, not constants).
    def init(self, nbrs, params, motion, velocity):
        """Initial states (leaves (C, ...)) with the rates at t = 0."""
        sys = self.simulation.system
        return jax.vmap(lambda nb, p, m, v: sys.init(p, nb, m, v)[0])(nbrs, params, motion,
                                                                       velocity)

    def step(self, states, nbrs, params, motion):
        """One leap-frog step of every case; the neighbour lists are updated together."""
        sys = self.simulation.system
        v_half, position = jax.vmap(sys.drift)(states)
        nbrs, rebuilt = sys.neighbors.update_batch(jax.vmap(sys.all_positions)(position), nbrs)
        states = jax.vmap(sys.complete)(states, v_half, position, nbrs, params, motion)
        return states, nbrs, rebuilt

    def measure(self, states, params, motion, rebuilds=0):
        """Probe elevations (C, P), sensor pressures (C, S) and health of every case."""
        return jax.vmap(self.simulation.measure, in_axes=(0, 0, None, 0))(
            states, params, rebuilds, motion)

    def chunk(self, states, nbrs, params, motion, n_outputs: int, devices: int = 1,
              width: int | None = None):
        """``n_outputs`` output intervals of every case; returns (states, nbrs, (elevation
        (n, C, P), pressure (n, C, S), health dict of (n, C))).

        ``width`` cases per device advance together (vmapped, one shared rebuild test); the
        C / (devices x width) such sub-batches run one after another inside the same
        program (``lax.map``). The case axis is laid out as ``devices`` contiguous blocks, as a
        ``NamedSharding`` over the devices splits it. Default width: all cases at once.
        """
        c = jax.tree.leaves(states)[0].shape[0]
        width = c // devices if width is None else width
        m = c // (devices * width)
        if m * devices * width != c:
            raise ValueError(f"chunk: {c} cases do not split into {devices} devices x "
                             f"{width} wide sub-batches")
        if m == 1:
            return self._chunk(states, nbrs, params, motion, n_outputs)

        def split(tree):   # (C, ...) -> (m, devices * width, ...), device blocks kept
            return jax.tree.map(lambda x: x.reshape((devices, m, width) + x.shape[1:])
                                .swapaxes(0, 1).reshape((m, devices * width) + x.shape[1:]),
                                tree)

        def join(tree, axis=0):   # inverse of split on ``axis`` and ``axis + 1``
            def one(x):
                x = jnp.moveaxis(x, (axis, axis + 1), (0, 1))
                x = x.reshape((m, devices, width) + x.shape[2:]).swapaxes(0, 1)
                x = x.reshape((c,) + x.shape[3:])
                return jnp.moveaxis(x, 0, axis)
            return jax.tree.map(one, tree)

        def sub(args):
            return self._chunk(*args, n_outputs)

        states, nbrs, meas = jax.lax.map(sub, split((states, nbrs, params, motion)))
        # meas leaves are (m, n, G, ...): bring the case axis back to position 1.
        meas = jax.tree.map(lambda x: jnp.moveaxis(x, 0, 1), meas)
        return join(states), join(nbrs), join(meas, axis=1)

    def _chunk(self, states, nbrs, params, motion, n_outputs: int):
        steps = self.simulation.system.steps_per_output

        def interval(carry, _):
            def body(c, _):
                s, nb, count = c
                s, nb, rebuilt = self.step(s, nb, params, motion)
                return (s, nb, count + rebuilt.astype(jnp.int32)), None

            s, nb = carry
            (s, nb, count), _ = jax.lax.scan(body, (s, nb, jnp.zeros((), jnp.int32)), None,
                                             length=steps)
            return (s, nb), self.measure(s, params, motion, count)

        (states, nbrs), meas = jax.lax.scan(interval, (states, nbrs), None, length=n_outputs)
        return states, nbrs, meas


def make_batch(cases: list[SweepCase], simulation: Simulation | None = None) -> BatchRun:
    """The batch of one group's cases (all must share a signature, see :func:`group_cases`).
    ``simulation`` is the group's :class:`Simulation` if already built (the cases share it)."""
    if len({_signature(c) for c in cases}) != 1:
        raise ValueError("make_batch: cases differ in more than traced values; group them "
                         "with group_cases first")
    first = cases[0].scene
    sim = make_simulation(first, energy_budget=False) if simulation is None else simulation
    dtype = sim.system.dtype
    params = _stack([make_params(c.scene, dtype) for c in cases])
    params = dataclasses.replace(params, balsara=first.numerics.balsara)
    motion = _stack([make_motion(c.scene, keep_zero=True, dtype=dtype) for c in cases])
    velocity = jnp.stack([jnp.asarray(initial_fluid(c.scene).velocity, dtype) for c in cases])
    return BatchRun(simulation=sim, cases=tuple(cases), params=params, motion=motion,
                    initial_velocity=velocity)


def _case_bytes(sim: Simulation) -> tuple[int, int]:
    """(bytes a case holds between steps, bytes of one force pass) at the initial neighbour
    capacity: the state and the list (4-byte slots), and about 40 words per pair slot of
    per-pair temporaries."""
    sys = sim.system
    n = sys.n_fluid + sys.n_wall
    slots = sys.neighbors.fns.allocate(sys.all_positions(sys.initial_position)).max_occupancy
    item = jnp.dtype(sys.dtype).itemsize
    return n * slots * 4 + 16 * n * item, n * slots * 40 * item


def batch_layout(sim: Simulation, n_cases: int, devices, width: int | None = None,
                 batch_size: int | None = None) -> tuple[int, int]:
    """(width, cases per jitted call) for a group of ``n_cases`` cases over ``devices``.

    ``width`` is how many cases one device advances together (vmapped). On CPU devices it
    is 1: a wider vmap was slower there (0.71x the throughput of sequential runs for 5 cases
    at dx = 0.02), and the cores are used by one case per device instead. On accelerators it
    is as many as fit in a quarter of the free device memory. Cases per call is all of them
    (rounded up to a multiple of devices x width) unless ``batch_size`` caps it or the
    cases' states do not fit in a quarter of the free memory.
    """
    d = len(devices)
    state_bytes, pass_bytes = _case_bytes(sim)
    free = _free_memory(devices[0])
    if width is None:
        if devices[0].platform == "cpu":
            width = 1
        else:
            width = max(1, min(math.ceil(n_cases / d), int(0.25 * free // pass_bytes)))
    group = d * width
    per_call = batch_size or max(group, int(0.25 * free * d // state_bytes))
    per_call = min(per_call, math.ceil(n_cases / group) * group)
    per_call = max(group, per_call - per_call % group)
    return width, per_call


def _free_memory(dev) -> int:
    """Free bytes on ``dev`` (an accelerator's memory statistics; host memory for CPUs)."""
    try:
        stats = dev.memory_stats() if dev.process_index == jax.process_index() else None
    except Exception:  # noqa: BLE001  (platforms without memory statistics)
        stats = None
    if stats and "bytes_limit" in stats:
        return int(stats["bytes_limit"] - stats.get("bytes_in_use", 0))
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2)


# --------------------------------------------------------------------------------------------
# Sharding over devices
# --------------------------------------------------------------------------------------------


def _sharding(devices):
    if devices is None or len(devices) <= 1:
        return None
    mesh = jax.sharding.Mesh(np.asarray(devices), ("case",))
    return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("case"))


def _place(tree, sharding):
    if sharding is None:
        return tree
    return jax.tree.map(lambda x: jax.device_put(x, sharding), tree)


def _pad(cases: list[SweepCase], multiple: int) -> list[SweepCase]:
    extra = (-len(cases)) % multiple
    return cases + [cases[-1]] * extra


def _copy_case(tree, dst: int, src: int):
    return jax.tree.map(lambda x: x.at[dst].set(x[src]), tree)


def _fetch(tree):
    """Device values to host numpy, gathering across processes when distributed."""
    if jax.process_count() == 1:
        return jax.device_get(tree)
    from jax.experimental import multihost_utils

    def one(x):
        if isinstance(x, jax.Array) and not x.is_fully_addressable:
            return np.asarray(multihost_utils.process_allgather(x, tiled=True))
        return np.asarray(jax.device_get(x))

    return jax.tree.map(one, tree)


# --------------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------------


def sweep(scene: Scene, out: str | Path | None = None, progress: bool = True, plot: bool = True,
          batch_size: int | None = None, devices=None, neighbor_capacity: int | None = None,
          width: int | None = None):
    """Run every case of ``scene.sweep`` and write ``out/results.h5`` (default
    ``runs/<name>/``) with a leading case axis, and the plot ``out/sweep.png``.

    ``batch_size`` caps the cases per jitted batch (default ``[sweep] batch_size``, else what
    fits in memory); ``devices`` are the devices the case axis is sharded over (default all of
    ``jax.devices()``); ``neighbor_capacity`` fixes the initial neighbour slots (a small
    value exercises the overflow recovery); ``width`` how many cases a device advances at
    once (default :func:`batch_layout`). Modal models (``model = "linear" |
    "second_order"``) run case by case.
    Returns the :class:`~jaxslosh.io.SweepResults`; raises :class:`SweepError` after writing
    everything if some case went bad.
    """
    cases = sweep_cases(scene)
    if scene.model == "auto":
        raise SceneError('model: a sweep needs model = "sph", "linear" or "second_order" '
                         '(run "jaxslosh check" to see what "auto" picks for a case)')
    out = Path(out) if out is not None else Path("runs") / scene.name
    groups = group_cases(cases)
    times = np.arange(int(round(scene.run.duration / scene.run.output_interval)) + 1
                      ) * scene.run.output_interval
    lead = jax.process_index() == 0       # with several processes, process 0 writes
    writer = (SweepWriter(out / "results.h5", scene, cases, groups, times,
                          health=scene.model == "sph") if lead else _NullWriter())
    progress = progress and lead
    if progress and scene.model == "sph":
        print(f"{scene.name}: {len(cases)} cases in {len(groups)} group(s) of one compiled "
              "batch each" + ("" if len(groups) == 1 else
                              " (cases differ in more than the motion and viscosity: "
                              + ", ".join(f"group {g}: {len(gc)} cases" for g, gc in
                                          enumerate(groups)) + ")"))
    t_start = wallclock.perf_counter()
    failures = []
    try:
        if scene.model == "sph":
            for g, group in enumerate(groups):
                failures += _run_group(group, g, writer, progress, batch_size or
                                       (scene.sweep.batch_size if scene.sweep else None),
                                       devices, neighbor_capacity, width)
        else:
            _run_modal_cases(cases, writer, progress)
        writer.set_attrs(wall_time_s=wallclock.perf_counter() - t_start)
        writer.close("completed" if not failures else
                     f"completed with {len(failures)} failed case(s)")
    except BaseException as exc:
        writer.close(f"failed: {type(exc).__name__}: {exc}")
        raise
    if not lead:
        return None
    if plot:
        from jaxslosh.plot import plot_sweep

        plot_sweep(out)
    if failures:
        raise SweepError("; ".join(f"case {i} ({label}): {msg}" for i, label, msg in failures))
    return load_results(out)


class _NullWriter:
    """The writer of processes other than 0 in a multi-process sweep: writes nothing."""

    def __getattr__(self, name):
        return lambda *args, **kwargs: None


def _run_modal_cases(cases: list[SweepCase], writer: SweepWriter, progress: bool) -> None:
    from jaxslosh.modal import _output_times, probe_elevation, sensor_pressure, solve_modal

    for c in tqdm(cases, disable=not progress, desc=f"{cases[0].scene.name} (modal)"):
        sc = c.scene
        motion = make_motion(sc)
        sol = solve_modal(sc, _output_times(sc), second_order=sc.model == "second_order",
                          motion=motion)
        writer.write_rows([c.index], 0, {
            "probes/elevation": np.asarray(probe_elevation(sc, sol))[None],
            "sensors/pressure": np.asarray(sensor_pressure(sc, sol, motion))[None]})
        writer.set_case_status(c.index, "completed")


def _run_group(group: list[SweepCase], g: int, writer: SweepWriter, progress: bool,
               batch_size: int | None, devices, neighbor_capacity, width) -> list:
    devices = list(jax.devices()) if devices is None else list(devices)
    # shared by every call of the group; sweeps keep no energy budget (single runs do)
    sim = make_simulation(group[0].scene, energy_budget=False)
    width, per_call = batch_layout(sim, len(group), devices, width, batch_size)
    if progress:
        print(f"group {g}: {len(group)} cases on {len(devices)} device(s), {width} per device "
              f"at a time, {min(per_call, len(group))} per jitted call")
    failures = []
    for start, stop, devs in plan_calls(len(group), devices, width, per_call):
        failures += _run_batch(group[start:stop], sim, g, writer, progress, devs,
                               width if len(devs) > 1 else 1, neighbor_capacity)
    return failures


def plan_calls(n_cases: int, devices, width: int, per_call: int) -> list[tuple[int, int, list]]:
    """(start, stop, devices) of each jitted call of a group: calls of ``per_call`` cases over
    all devices; cases left over that do not fill every device run on the first device alone
    (padding them with discarded copies would idle a core's worth of work)."""
    devices = list(devices)
    group = len(devices) * width
    calls, start = [], 0
    while start < n_cases:
        stop = min(start + per_call, n_cases)
        full = start + (stop - start) // group * group
        if full > start:
            calls.append((start, full, devices))
        if stop > full:
            calls.append((full, stop, devices[:1] if len(devices) > 1 else devices))
        start = stop
    return calls


def _run_batch(cases: list[SweepCase], sim: Simulation, g: int, writer: SweepWriter,
               progress: bool, devices, width: int, neighbor_capacity) -> list:
    n_real = len(cases)
    padded = _pad(cases, len(devices) * width)
    batch = make_batch(padded, sim)
    sharding = _sharding(devices)
    sim, sys = batch.simulation, batch.simulation.system
    scene = cases[0].scene
    n_outputs = sim.n_outputs
    per_chunk = sim.outputs_per_chunk
    index = [c.index for c in cases]
    writer.set_group_attrs(index, g, sys)
    active = np.array([True] * n_real + [False] * (len(padded) - n_real))
    inputs = (_place(batch.params, sharding), _place(batch.motion, sharding))

    def allocate(positions, capacity=None, exact=False):
        return _place(sys.neighbors.allocate_batch(_fetch(positions), capacity, exact),
                      sharding)

    chunk_fn = jax.jit(functools.partial(batch.chunk, devices=len(devices), width=width),
                       static_argnums=4)
    start_pos = jnp.broadcast_to(sys.all_positions(sys.initial_position),
                                 (len(padded),) + (sys.n_fluid + sys.n_wall, 2))
    nbrs = allocate(start_pos, neighbor_capacity, exact=neighbor_capacity is not None)
    reallocations = 0
    while np.any(_fetch(nbrs.did_buffer_overflow)):
        nbrs = allocate(start_pos, _grown(nbrs))
        reallocations += 1
    base_capacity = int(nbrs.max_occupancy)
    states = jax.jit(batch.init)(nbrs, *inputs, _place(batch.initial_velocity, sharding))
    elev, pres, health = _fetch(jax.jit(batch.measure)(states, *inputs))
    _write(writer, index, 0, elev[None], pres[None], {k: health[k][None] for k in HEALTH_SERIES},
           active)
    _snapshot(writer, index, sys, states, batch, 0, n_real)
    snap_every = snapshot_every(scene, n_outputs)
    done = 0
    failures = []
    label = f"{scene.name} [{index[0]}..{index[-1]}]"
    bar = tqdm(total=scene.run.duration, disable=not progress, unit="s", desc=label,
               bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s simulated "
                          "[{elapsed}<{remaining}{postfix}]")
    t0 = wallclock.perf_counter()
    while done < n_outputs:
        n = min(per_chunk, n_outputs - done)
        new_states, new_nbrs, meas = chunk_fn(states, nbrs, *inputs, n)
        overflow = np.asarray(_fetch(new_nbrs.did_buffer_overflow)).reshape(-1) & active
        if overflow.any():
            step0 = done * sys.steps_per_output
            if _grown(nbrs) <= MAX_NEIGHBOR_GROWTH * base_capacity:
                nbrs = allocate(jax.vmap(sys.all_positions)(states.position), _grown(nbrs))
                reallocations += 1
                bar.write(f"neighbour list overflow at t = {step0 * sys.dt:.3f} s: "
                          f"reallocated the batch with {nbrs.max_occupancy} slots, recomputing")
                continue
            # The cases that still overflow are clumping or blown up: they fail, the others
            # recompute the chunk at the same capacity.
            message = clumping_message(base_capacity, nbrs, step0, sys.dt,
                                       step0 + n * sys.steps_per_output)
            for k in np.flatnonzero(overflow):
                writer.set_case_status(index[k], f"failed: {message}")
                failures.append((index[k], cases[k].label, message))
                bar.write(f"case {index[k]} ({cases[k].label}) failed: {message}")
                active[k] = False
            if not active.any():
                break
            states, nbrs = _heal_dead_slots(states, nbrs, active)
            continue
        elev, pres, health = _fetch(meas)     # (n, C, ...)
        steps = (done + np.arange(n) + 1) * sys.steps_per_output
        times = steps * sys.dt
        for k in np.flatnonzero(active):
            failure = _health_failure({key: v[:, k] for key, v in health.items()}, times, steps)
            if failure is not None:
                keep = failure[0] + 1
                _write(writer, [index[k]], done + 1, elev[:keep, k:k + 1], pres[:keep, k:k + 1],
                       {key: health[key][:keep, k:k + 1] for key in HEALTH_SERIES}, [True])
                writer.set_case_status(index[k], f"failed: {failure[1]}")
                failures.append((index[k], cases[k].label, failure[1]))
                bar.write(f"case {index[k]} ({cases[k].label}) failed: {failure[1]}")
                active[k] = False
        if not active.any():
            states, nbrs = new_states, new_nbrs
            break
        _write(writer, index, done + 1, elev, pres, {k: health[k] for k in HEALTH_SERIES}, active)
        states, nbrs = _heal_dead_slots(new_states, new_nbrs, active)
        done += n
        if done % snap_every == 0 or done == n_outputs:
            _snapshot(writer, index, sys, states, batch, done, n_real, active)
        bar.update(n * scene.run.output_interval)
        elapsed = wallclock.perf_counter() - t0
        bar.set_postfix_str(f"{len(cases)} cases, "
                            f"{done * scene.run.output_interval / elapsed:.3f} sim s/s")
    bar.close()
    for k in np.flatnonzero(active[:n_real]):
        writer.set_case_status(index[k], "completed")
    writer.set_group_attrs(index, g, sys, wall_time_s=wallclock.perf_counter() - t0,
                           neighbor_capacity=int(nbrs.max_occupancy),
                           neighbor_reallocations=reallocations)
    return failures


def _heal_dead_slots(states, nbrs, active):
    """Copy a healthy case into every inactive slot (its output is discarded), so a failed
    case cannot overflow or poison the shared rebuild test of the batch."""
    src = int(np.flatnonzero(active)[0])
    for k in np.flatnonzero(~active):
        states = _copy_case(states, int(k), src)
        nbrs = _copy_case(nbrs, int(k), src)
    return states, nbrs


def _write(writer, index, row, elev, pres, health, active):
    """Rows from ``row`` on for the active cases of a batch (arrays (n, C, ...))."""
    sel = [i for i, a in enumerate(active) if a and i < len(index)]
    if not sel:
        return
    writer.write_rows([index[i] for i in sel], row, {
        "probes/elevation": np.moveaxis(elev[:, sel], 1, 0),
        "sensors/pressure": np.moveaxis(pres[:, sel], 1, 0),
        **{f"health/{k}": np.moveaxis(np.asarray(v)[:, sel], 1, 0) for k, v in health.items()}})


def _snapshot(writer, index, sys, states, batch, row, n_real, active=None):
    s = _fetch(states)
    p = np.asarray(jax.vmap(pressure_from_density)(jnp.asarray(s.density), batch.params))
    keep = [k for k in range(n_real) if active is None or active[k]]
    writer.snapshot(row, float(row * sys.steps_per_output * sys.dt), [index[k] for k in keep],
                    position=s.position[keep], velocity=s.velocity[keep],
                    density=s.density[keep], pressure=p[keep])
