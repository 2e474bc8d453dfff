"""Throughput of the SPH step on the Faltinsen scene (configs/faltinsen_T1.3.toml).

For each resolution: compile once, then time a window of sloshing motion (default t = 0-2 s,
the first two forcing periods, neighbour rebuilds included) and print one JSON line:

    particles, fluid, steps, rebuilds, ms_per_step, particle_steps_per_s,
    pair_interactions_per_s (fluid pairs within the kernel support 3h, each counted once per
    fluid row), wall_s_per_sim_s, compile_s, device

    python benchmarks/throughput.py                 # dx = 0.02 and 0.01
    python benchmarks/throughput.py --dx 0.04 --duration 1.0
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import jax
import jax.numpy as jnp

import jaxslosh
from jaxslosh.driver import make_simulation

CONFIG = Path(__file__).parents[1] / "configs" / "faltinsen_T1.3.toml"


def measure(dx: float, duration: float, dtype: str) -> dict:
    scene = jaxslosh.load_scene(CONFIG, {"numerics.dx": dx, "numerics.dtype": dtype,
                                         "run.duration": duration, "run.snapshot_interval": 0.0})
    sim = make_simulation(scene)
    system = sim.system
    params = system.params
    state, nbrs = system.init(params)
    chunk = jax.jit(sim.chunk)
    t0 = time.perf_counter()
    jax.block_until_ready(chunk.lower(state, nbrs, params).compile())
    compile_s = time.perf_counter() - t0
    steps = rebuilds = pairs = 0
    t0 = time.perf_counter()
    done = 0
    while done < sim.n_outputs:
        new_state, new_nbrs, meas = chunk(state, nbrs, params)
        if bool(new_nbrs.did_buffer_overflow):
            nbrs = system.neighbors.allocate(system.all_positions(state.position),
                                             int(nbrs.max_occupancy * 1.5))
            continue
        jax.block_until_ready(new_state)
        state, nbrs = new_state, new_nbrs
        n = meas[0].shape[0]
        done += n
        steps += n * system.steps_per_output
        rebuilds += int(jnp.sum(meas[2]["rebuilds"]))
    wall = time.perf_counter() - t0
    # Interacting pairs (r < 3h) of the fluid rows at the end of the window.
    nf = system.n_fluid
    pos = system.all_positions(state.position)
    idx = nbrs.idx[:nf]
    valid = idx < pos.shape[0]
    dr = pos[:nf, None, :] - pos[jnp.where(valid, idx, 0)]
    within = valid & (jnp.sum(dr * dr, -1) < (3 * scene.smoothing_length) ** 2)
    pairs = int(jnp.sum(within))
    n = system.n_fluid + system.n_wall
    return dict(dx=dx, dtype=dtype, particles=n, fluid=system.n_fluid, wall=system.n_wall,
                steps=steps, rebuilds=rebuilds, neighbor_slots=int(nbrs.max_occupancy),
                ms_per_step=1e3 * wall / steps,
                particle_steps_per_s=n * steps / wall,
                fluid_particle_steps_per_s=system.n_fluid * steps / wall,
                pair_interactions_per_s=pairs * steps / wall,
                wall_s_per_sim_s=wall / duration, compile_s=compile_s,
                device=f"{jax.devices()[0].device_kind} "
                       f"({platform.processor() or platform.machine()})")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dx", type=float, nargs="+", default=[0.02, 0.01])
    p.add_argument("--duration", type=float, default=2.0, help="simulated seconds timed")
    p.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    args = p.parse_args()
    for dx in args.dx:
        print(json.dumps(measure(dx, args.duration, args.dtype)), flush=True)


if __name__ == "__main__":
    main()
