"""Throughput of a sweep's batch against the same cases run one after another.

    python benchmarks/batch.py [--dx 0.02] [--cases 5 16] [--duration 1.0] [--json]

The cases are the paper's coupled surge-pitch study (configs/cuiliu_coupled.toml, five cases)
and, for 16, a frequency sweep of surge (0.7-1.3 omega1). Both sides run the engine's program
(:func:`jaxslosh.engine.program.batch_chunk`, the forward loop that ``jaxslosh run`` and
``jaxslosh sweep`` use): the batch as ``jaxslosh sweep`` lays it out (the CPU split into one
JAX device per usable core, :func:`jaxslosh.use_host_devices`; cases split over the devices,
``plan_calls``), the sequential side one case at a time on one device, as ``jaxslosh run``
runs it. Each side is timed over ``--duration`` simulated seconds after one chunk of warm-up
that pays the compilation; neighbour rebuilds are included. Reports particle-steps per second
and the ratio batch / sequential (the issue's goal: >= 1.3 for 5 cases at dx = 0.02).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import platform
import time
from pathlib import Path

# isort: off
import jaxslosh
jaxslosh.use_host_devices()       # before JAX starts: one CPU device per usable core
import jax  # noqa: E402
import numpy as np  # noqa: E402
# isort: on

from jaxslosh.engine.program import (  # noqa: E402
    batch_chunk,
    case_inputs,
    make_simulation,
    stack_inputs,
)
from jaxslosh.runtime import usable_cores  # noqa: E402
from jaxslosh.scene import Sweep, load_scene, sweep_cases  # noqa: E402
from jaxslosh.studies.sweep import batch_layout, plan_calls  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def cases_for(n: int, dx: float):
    """The five coupled cases (n = 5), else n surge frequency ratios in 0.7-1.3."""
    scene = load_scene(ROOT / "configs/cuiliu_coupled.toml", [f"numerics.dx={dx:g}",
                                                              "run.duration=4.0"])
    if n == 5:
        return sweep_cases(scene)[:5]     # the paper's five (cases 5, 6 are for superposition)
    ratios = tuple(float(r) for r in np.linspace(0.7, 1.3, n))
    scene = dataclasses.replace(scene, sweep=Sweep(
        parameters=(("surge.frequency_ratio", ratios),), mode="grid"))
    return sweep_cases(scene)


def _timed(sim, inputs, devices, width, outputs, n_chunks):
    """(seconds for n_chunks chunks after a warm-up one, seconds of the warm-up chunk
    (compilation included)) of the cases ``inputs`` (leading axis C) over ``devices``."""
    mesh = jax.sharding.Mesh(np.asarray(devices), ("case",)) if len(devices) > 1 else None
    place = ((lambda t: t) if mesh is None else functools.partial(
        jax.device_put, device=jax.sharding.NamedSharding(mesh,
                                                          jax.sharding.PartitionSpec("case"))))
    sys = sim.system
    start = jax.vmap(sim.all_positions)(inputs, inputs.position)
    nbrs = sys.neighbors.allocate_batch(start)
    nbrs = place(sys.neighbors.allocate_batch(start, int(nbrs.max_occupancy * 1.3)))
    inputs = place(inputs)
    states = jax.jit(jax.vmap(sim.init))(inputs, nbrs)
    fn = jax.jit(lambda s, nb: batch_chunk(sim, inputs, s, nb, outputs, mesh, width)[:2])
    t0 = time.perf_counter()
    states, nbrs = jax.block_until_ready(fn(states, nbrs))       # compile + first chunk
    warm = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(n_chunks):
        states, nbrs = fn(states, nbrs)
    jax.block_until_ready(states)
    assert not bool(jax.numpy.any(nbrs.did_buffer_overflow)), "raise the capacity"
    return time.perf_counter() - t0, warm


def measure(n: int, dx: float, duration: float) -> dict:
    cases = cases_for(n, dx)
    sim = make_simulation(cases[0].scene)
    sys = sim.system
    inputs = [case_inputs(c.scene, sys, keep_zero=True) for c in cases]
    outputs = max(1, int(round(0.25 / sim.scene.run.output_interval)))   # 0.25 s per chunk
    n_chunks = max(1, int(round(duration / (outputs * sim.scene.run.output_interval))))
    steps = n_chunks * outputs * sys.steps_per_output
    particles = sys.n_fluid + sys.n_wall

    devices = jax.devices()
    width, per_call = batch_layout(sim, len(cases), devices)
    t_batch = warm_batch = 0.0
    for start, stop, devs in plan_calls(len(cases), devices, width, per_call):
        t, warm = _timed(sim, stack_inputs(inputs[start:stop]), devs,
                         width if len(devs) > 1 else 1, outputs, n_chunks)
        t_batch, warm_batch = t_batch + t, warm_batch + warm
    t_seq = warm_seq = 0.0
    for one in inputs:
        t, warm = _timed(sim, stack_inputs([one]), devices[:1], 1, outputs, n_chunks)
        t_seq, warm_seq = t_seq + t, warm_seq + warm
    return dict(cases=len(cases), devices=len(devices), width=width, dx=dx,
                particles=particles, steps=steps, energy_budget=sys.energy_budget,
                simulated_s=steps * sys.dt, batch_wall_s=t_batch, sequential_wall_s=t_seq,
                batch_particle_steps_per_s=len(cases) * particles * steps / t_batch,
                sequential_particle_steps_per_s=len(cases) * particles * steps / t_seq,
                ratio=t_seq / t_batch, batch_first_chunk_s=warm_batch,
                sequential_first_chunks_s=warm_seq,
                ratio_with_compilation=(t_seq + warm_seq) / (t_batch + warm_batch))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.02)
    ap.add_argument("--cases", type=int, nargs="+", default=[5, 16])
    ap.add_argument("--duration", type=float, default=1.0, help="simulated s timed per case")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    rows = []
    for n in args.cases:
        r = measure(n, args.dx, args.duration)
        r.update(machine=f"{platform.machine()} {usable_cores()} usable cores of "
                         f"{os.cpu_count()}, {jax.devices()[0].device_kind}",
                 jax=jax.__version__, date=time.strftime("%Y-%m-%d"))
        rows.append(r)
        if not args.json:
            print(f"{r['cases']:3d} cases, dx = {r['dx']:g}, {r['particles']} particles, "
                  f"{r['steps']} steps, {r['devices']} devices: batch {r['batch_wall_s']:.1f} s "
                  f"({r['batch_particle_steps_per_s'] / 1e6:.2f} M p-steps/s), sequential "
                  f"{r['sequential_wall_s']:.1f} s "
                  f"({r['sequential_particle_steps_per_s'] / 1e6:.2f} M p-steps/s): "
                  f"ratio {r['ratio']:.2f}x ({r['ratio_with_compilation']:.2f}x counting "
                  "the first chunk of each, compilation included)", flush=True)
    if args.json:
        print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    from jaxslosh.runtime import float64

    with float64():      # as jaxslosh.sweep and jaxslosh.run scope it
        main()
