"""A 2-device CPU sweep two ways (issue 21, item 3): the engine's ``shard_map``, in which each
device runs its own cases' loops and calls the host neighbour builder (numba, through
``jax.pure_callback``) with its own cases' positions only, against the same per-case loops
(one after another) under a plain ``jit`` with the case axis sharded, which JAX's partitioner
cannot split around a host callback: it gathers every case to one device and runs them there.

Four cases of the Faltinsen scene (surge amplitudes 0.01 - 0.04 m) at ``--dx``, from rest,
``--duration`` simulated seconds, each way compiled then timed twice (best kept); the probe
series of the two ways are compared (they run the same steps, so they agree to round-off).
One JSON line per way (compile_s, run_s, cases, devices, host builds per run), then a
``ratio`` line. (The plain jit also makes XLA warn "Involuntary full rematerialization ...
{maximal device=0}": the callback's operands are gathered to device 0.)

    python benchmarks/sharded_sweep.py [--dx 0.04] [--duration 0.5] [--json docs/sharded_sweep.json]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

# isort: off
import jaxslosh  # (before jax: log level, cache)
jaxslosh.use_host_devices(2)
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
# isort: on

from _report import report  # noqa: E402  (benchmarks/_report.py)

from jaxslosh.engine.program import (  # noqa: E402
    batch_chunk,
    case_inputs,
    make_simulation,
    stack_inputs,
)
from jaxslosh.sph import neighbors  # noqa: E402

CONFIG = Path(__file__).parents[1] / "configs" / "faltinsen_T1.3.toml"
AMPLITUDES = (0.01, 0.02, 0.03, 0.04)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dx", type=float, default=0.04)
    p.add_argument("--duration", type=float, default=0.5)
    p.add_argument("--json")
    args = p.parse_args()
    devices = jax.devices()
    if len(devices) < 2:
        raise SystemExit("needs 2 JAX devices (jaxslosh.use_host_devices(2) found fewer)")
    mesh = jax.sharding.Mesh(np.asarray(devices[:2]), ("case",))   # as jaxslosh sweep makes it
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("case"))
    scenes = [jaxslosh.load_scene(CONFIG, {"numerics.dx": args.dx, "run.duration": args.duration,
                                           "surge.amplitude": a}) for a in AMPLITUDES]
    sim = make_simulation(scenes[0], energy_budget=False)
    sys = sim.system
    inputs = stack_inputs([case_inputs(s, sys) for s in scenes])
    positions = jax.vmap(sim.all_positions)(inputs, inputs.position)
    nbrs = sys.neighbors.allocate_batch(positions)
    nbrs = sys.neighbors.allocate_batch(positions, int(1.5 * nbrs.max_occupancy))
    states = jax.vmap(sim.init)(inputs, nbrs)
    n_out = sim.n_outputs

    # Count the host builds (wrapping the builder the callback calls).
    seen: list[tuple] = []
    build = neighbors.host_neighbor_list

    def spying(q, grid, capacity):
        seen.append(tuple(np.shape(q)[:-2]))
        return build(q, grid, capacity)

    neighbors.host_neighbor_list = spying

    def one(args_):
        return sim.chunk(*args_, n_out)

    def unrolled(fn, tree):
        """fn on each case in turn, stacked (lax.map refuses a sharded case axis; vmap would
        turn each case's while_loop and rebuild cond into lock-step selects)."""
        outs = [fn(jax.tree.map(lambda x, k=k: x[k], tree)) for k in range(len(scenes))]
        return jax.tree.map(lambda *xs: jnp.stack(xs), *outs)

    ways = {
        "shard_map": jax.jit(lambda i, s, nb: batch_chunk(sim, i, s, nb, n_out, mesh=mesh)),
        "sharded_jit": jax.jit(lambda i, s, nb: unrolled(one, (i, s, nb)),
                               in_shardings=sharding, out_shardings=sharding),
    }
    placed = jax.device_put((inputs, states, nbrs), sharding)
    rows, series = [], {}
    for name, fn in ways.items():
        t0 = time.perf_counter()
        compiled = fn.lower(*placed).compile()
        compile_s = time.perf_counter() - t0
        best = np.inf
        for _ in range(2):
            seen.clear()
            t0 = time.perf_counter()
            out = jax.block_until_ready(compiled(*placed))
            best = min(best, time.perf_counter() - t0)
        series[name] = np.asarray(out[2]["probes/elevation"])
        rows.append(dict(way=name, dx=args.dx, duration_s=args.duration, cases=len(scenes),
                         devices=len(devices), particles=int(positions.shape[1]),
                         compile_s=round(compile_s, 2), run_s=round(best, 2),
                         builds_per_run=len(seen),
                         overflow=bool(jnp.any(out[1].did_buffer_overflow))))
    neighbors.host_neighbor_list = build
    diff = float(np.max(np.abs(series["shard_map"] - series["sharded_jit"])))
    rows.append(dict(way="ratio", sharded_jit_over_shard_map=round(rows[1]["run_s"]
                                                                   / rows[0]["run_s"], 2),
                     probe_max_difference_m=diff))
    report(rows, args.json)


if __name__ == "__main__":
    main()
