"""Throughput of a vmapped batch against the same cases run one after another.

    python benchmarks/batch.py [--dx 0.02] [--cases 5 16] [--duration 1.0] [--json]

The cases are the paper's coupled surge-pitch study (configs/cuiliu_coupled.toml, five cases)
and, for 16, a frequency sweep of surge (0.7-1.3 omega1). Both sides run the same compiled
step on the same states for ``--duration`` simulated seconds, after one chunk of warm-up that
pays the compilation; neighbour rebuilds are included (the batch rebuilds all lists when any
case needs it, a single run when it needs it). Reports particle-steps per second and the
ratio batch / sequential (the issue's goal: >= 1.0 on 2 CPU cores).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time
from pathlib import Path

# isort: off
import jaxslosh  # noqa: F401  (before jax: one CPU device per core, log level)
import jax
import numpy as np
# isort: on

from jaxslosh.batch import _place, _sharding, batch_layout, make_batch, plan_calls
from jaxslosh.scene import Sweep, load_scene, sweep_cases

ROOT = Path(__file__).resolve().parents[1]


def cases_for(n: int, dx: float):
    """The five coupled cases (n = 5), else n surge frequency ratios in 0.7-1.3."""
    scene = load_scene(ROOT / "configs/cuiliu_coupled.toml", [f"numerics.dx={dx:g}",
                                                              "run.duration=4.0"])
    if n == 5:
        return sweep_cases(scene)[:5]     # the paper's five (cases 5, 6 are for superposition)
    if n != 5:
        ratios = tuple(float(r) for r in np.linspace(0.7, 1.3, n))
        scene = dataclasses.replace(scene, sweep=Sweep(
            parameters=(("surge.frequency_ratio", ratios),), mode="grid"))
    return sweep_cases(scene)


def _time_chunks(fn, carry, n_chunks):
    """(seconds for n_chunks chunks after a warm-up one, carry, seconds of the warm-up chunk
    (compilation included))."""
    t0 = time.perf_counter()
    carry = fn(*carry)          # warm-up: compile and first chunk
    jax.block_until_ready(carry)
    warm = time.perf_counter() - t0
    t = time.perf_counter()
    for _ in range(n_chunks):
        carry = fn(*carry)
    jax.block_until_ready(carry)
    return time.perf_counter() - t, carry, warm


def measure(n: int, dx: float, duration: float) -> dict:
    cases = cases_for(n, dx)
    batch = make_batch(cases)
    sim = batch.simulation
    sys = sim.system
    outputs = max(1, int(round(0.25 / sim.scene.run.output_interval)))   # 0.25 s per chunk
    n_chunks = max(1, int(round(duration / (outputs * sim.scene.run.output_interval))))
    steps = n_chunks * outputs * sys.steps_per_output
    particles = sys.n_fluid + sys.n_wall

    # Batch: the sweep's program, laid out as jaxslosh.sweep lays it out (batch_layout and
    # plan_calls): the case axis sharded over the devices, ``width`` cases per device at a
    # time, cases that do not fill every device on the first device alone.
    devices = jax.devices()
    width, per_call = batch_layout(sim, len(cases), devices)
    t_batch = warm_batch = 0.0
    for start, stop, devs in plan_calls(len(cases), devices, width, per_call):
        t, warm = _time_batch(cases[start:stop], devs, width if len(devs) > 1 else 1,
                              outputs, n_chunks)
        t_batch, warm_batch = t_batch + t, warm_batch + warm

    # Sequential: each case with the single-run program (jax-md's own rebuild test).
    t_seq = warm_seq = 0.0
    for case in cases:
        single = make_batch([case])
        params = jax.tree.map(lambda x: x[0], single.params)
        motion = jax.tree.map(lambda x: x[0], single.motion)
        nb = sys.neighbors.allocate(sys.all_positions(sys.initial_position))
        nb = sys.neighbors.allocate(sys.all_positions(sys.initial_position),
                                    int(nb.max_occupancy * 1.3))
        state, nb = sys.init(params, nb, motion, single.initial_velocity[0])
        fn = jax.jit(lambda s, b, p=params, m=motion: _single_chunk(sim, s, b, p, m, outputs))
        dt, _, warm = _time_chunks(fn, (state, nb), n_chunks)
        t_seq, warm_seq = t_seq + dt, warm_seq + warm
    ps_batch = len(cases) * particles * steps / t_batch
    ps_seq = len(cases) * particles * steps / t_seq
    return dict(cases=len(cases), devices=len(devices), width=width, dx=dx,
                particles=particles, steps=steps,
                simulated_s=steps * sys.dt, batch_wall_s=t_batch, sequential_wall_s=t_seq,
                batch_particle_steps_per_s=ps_batch, sequential_particle_steps_per_s=ps_seq,
                ratio=t_seq / t_batch, batch_first_chunk_s=warm_batch,
                sequential_first_chunks_s=warm_seq,
                ratio_with_compilation=(t_seq + warm_seq) / (t_batch + warm_batch))


def _time_batch(cases, devices, width, outputs, n_chunks) -> float:
    batch = make_batch(cases)
    sys = batch.simulation.system
    sharding = _sharding(devices)
    params, motion = _place(batch.params, sharding), _place(batch.motion, sharding)
    start = jax.numpy.broadcast_to(sys.all_positions(sys.initial_position),
                                   (len(cases), sys.n_fluid + sys.n_wall, 2))
    nbrs = sys.neighbors.allocate_batch(start)
    nbrs = _place(sys.neighbors.allocate_batch(start, int(nbrs.max_occupancy * 1.3)), sharding)
    states = jax.jit(batch.init)(nbrs, params, motion, _place(batch.initial_velocity, sharding))
    chunk = jax.jit(lambda s, nb: batch.chunk(s, nb, params, motion, outputs, len(devices),
                                              width)[:2])
    t, (_, nb_end), warm = _time_chunks(chunk, (states, nbrs), n_chunks)
    assert not bool(jax.numpy.any(nb_end.did_buffer_overflow)), "raise the capacity"
    return t, warm


def _single_chunk(sim, state, nbrs, params, motion, outputs):
    def body(carry, _):
        s, nb = carry
        s, nb = jax.lax.scan(lambda c, _: (sim.system.step(c[0], c[1], params, motion), None),
                             (s, nb), None, length=sim.system.steps_per_output)[0]
        return (s, nb), sim.measure(s, params, 0, motion)

    (state, nbrs), _ = jax.lax.scan(body, (state, nbrs), None, length=outputs)
    return state, nbrs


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
        r.update(machine=f"{platform.machine()} {os.cpu_count()} cores, "
                         f"{jax.devices()[0].device_kind}", jax=jax.__version__)
        rows.append(r)
        if not args.json:
            print(f"{r['cases']:3d} cases, dx = {r['dx']:g}, {r['particles']} particles, "
                  f"{r['steps']} steps: batch {r['batch_wall_s']:.1f} s "
                  f"({r['batch_particle_steps_per_s'] / 1e6:.2f} M p-steps/s), sequential "
                  f"{r['sequential_wall_s']:.1f} s "
                  f"({r['sequential_particle_steps_per_s'] / 1e6:.2f} M p-steps/s): "
                  f"ratio {r['ratio']:.2f}x ({r['ratio_with_compilation']:.2f}x counting "
                  "the first chunk of each, compilation included)", flush=True)
    if args.json:
        print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
