"""Where the time of an SPH step goes, forward and in reverse mode: JAX's profiler over a jitted
``lax.scan`` of ``--steps`` kick-drift-kick steps at a fixed neighbour list (the Faltinsen
scene at ``--dx``, particles at their lattice with random velocities of 0.05 m/s, 1.3 x the
densest row's slots, as a calibration allocates), for:

- ``forward``: the steps;
- ``gradient``: d/d(alpha, initial velocities) of a scalar of the final state, each step
  rematerialised in the backward pass (``jax.checkpoint`` per step, as
  Simulation.gradient_series does by default);
- ``gradient_stacked``: the same without the per-step checkpoint: every step's pair-sized
  intermediates are stacked over the scan and read back;
- ``tangent``: forward mode, d/d(alpha) of the same scalar by ``jax.jvp`` with the pair sums'
  tangents reduced together (:func:`jaxslosh.sph.forces.tangent_sums_fused`), as the
  calibration's ``ad_mode = "forward"`` does.

Prints ms per step (best of 5) and, per kind, the XLA kernels grouped by name (ms per step),
largest first: ``dynamic-update-slice`` / ``copy`` fusions are the stacking of residuals,
``scatter`` the transposes of the neighbour gathers, ``reduce`` fusions the pair sums and
their transposes. One JSON line per kind with the top groups.

    python benchmarks/profile_step.py [--dx 0.02] [--steps 20] [--top 12]
        [--kinds forward gradient gradient_stacked tangent] [--json FILE]
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import glob
import gzip
import json
import os
import re
import tempfile
import time
from pathlib import Path

# isort: off
import jaxslosh  # (before jax: log level, cache)
import jax
import jax.numpy as jnp
import numpy as np
# isort: on

from _report import report  # benchmarks/_report.py

from jaxslosh.sph.forces import tangent_sums_fused
from jaxslosh.studies.run import make_simulation

CONFIG = Path(__file__).parents[1] / "configs" / "faltinsen_T1.3.toml"
KINDS = ("forward", "gradient", "gradient_stacked", "tangent")
_HOST = ("block_until_ready", "try_to_block", "ThunkExecutor", "stop_trace", "Pjit",
         "Execute", "$")


def _kernels(trace_dir: str, calls: int, steps: int) -> dict[str, float]:
    """ms per step of each kernel group in the newest trace under ``trace_dir``."""
    files = glob.glob(os.path.join(trace_dir, "**", "*.trace.json.gz"), recursive=True)
    events = json.load(gzip.open(max(files, key=os.path.getmtime)))
    events = events["traceEvents"] if isinstance(events, dict) else events
    total: collections.Counter = collections.Counter()
    for e in events:
        if e.get("ph") == "X" and not e["name"].startswith(_HOST):
            total[re.sub(r"[._]\d+$", "", e["name"])] += e.get("dur", 0)   # microseconds
    return {k: v / 1e3 / calls / steps for k, v in total.most_common()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dx", type=float, default=0.02)
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--top", type=int, default=12)
    p.add_argument("--kinds", nargs="+", default=list(KINDS), choices=KINDS)
    p.add_argument("--json")
    args = p.parse_args()
    scene = jaxslosh.load_scene(CONFIG, {"numerics.dx": args.dx})
    sim = make_simulation(scene, energy_budget=False)
    sy = sim.system
    state, nbrs = sy.init()
    rng = np.random.default_rng(0)
    state = dataclasses.replace(state, velocity=jnp.asarray(
        rng.normal(0.0, 0.05, state.velocity.shape), state.velocity.dtype))
    nbrs = sy.neighbors.allocate(sy.all_positions(state.position), int(1.3 * nbrs.max_occupancy))

    def final(alpha, velocity, remat):
        params = dataclasses.replace(sy.params, alpha=alpha)

        def body(s, _):
            v_half, position = sy.drift(s)
            return sy.complete(s, v_half, position, nbrs, params), None

        body = jax.checkpoint(body, prevent_cse=False) if remat else body
        s, _ = jax.lax.scan(body, dataclasses.replace(state, velocity=velocity), None,
                            length=args.steps)
        return jnp.sum(s.position[:, 1] ** 2) + jnp.sum(s.density)

    def tangent(a, v):
        with tangent_sums_fused():
            return jax.jvp(lambda b: final(b, v, False), (a,), (jnp.ones_like(a),))

    kinds = {
        "forward": jax.jit(lambda a, v: final(a, v, False)),
        "gradient": jax.jit(jax.grad(lambda a, v: final(a, v, True), argnums=(0, 1))),
        "gradient_stacked": jax.jit(jax.grad(lambda a, v: final(a, v, False), argnums=(0, 1))),
        "tangent": jax.jit(tangent),
    }
    kinds = {k: fn for k, fn in kinds.items() if k in args.kinds}
    alpha = jnp.asarray(scene.numerics.alpha, sy.dtype)
    rows = []
    for kind, fn in kinds.items():
        jax.block_until_ready(fn(alpha, state.velocity))
        best = np.inf
        for _ in range(5):
            t0 = time.perf_counter()
            jax.block_until_ready(fn(alpha, state.velocity))
            best = min(best, time.perf_counter() - t0)
        with tempfile.TemporaryDirectory() as trace:
            jax.profiler.start_trace(trace, create_perfetto_trace=True)
            for _ in range(3):
                jax.block_until_ready(fn(alpha, state.velocity))
            jax.profiler.stop_trace()
            groups = _kernels(trace, 3, args.steps)
        rows.append(dict(kind=kind, dx=args.dx, particles=sy.n_fluid + sy.n_wall,
                         slots=int(nbrs.idx.shape[1]), steps=args.steps,
                         ms_per_step=round(1e3 * best / args.steps, 3),
                         kernels_ms_per_step=round(sum(groups.values()), 3),
                         top={k: round(v, 3) for k, v in list(groups.items())[:args.top]}))
    report(rows, args.json)


if __name__ == "__main__":
    main()
