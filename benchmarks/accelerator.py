"""Particle-steps per second and memory of the SPH step on whatever device JAX sees (GPU, TPU or
CPU), at dx = 0.01, 0.005 and 0.0025 of the Faltinsen scene (configs/faltinsen_T1.3.toml:
12,024, ~45,000 and ~180,000 fluid + wall particles), with the builder the device gets by
default (jax-md's cell list off CPU, all inside the jitted step; ``JAXSLOSH_NEIGHBORS``
overrides it).

Each resolution runs in a fresh process (so that its peak memory is its own): compile, run
``--warmup`` simulated seconds untimed (the flow starts moving), then time ``--duration``
seconds of it (rebuilds included), as benchmarks/throughput.py does. One JSON line per
resolution:

    dx, particles, fluid, wall, steps, rebuilds, neighbor_slots, ms_per_step,
    particle_steps_per_s, pair_interactions_per_s, wall_s_per_sim_s, compile_s,
    device_peak_bytes (the device allocator's peak, where the device reports it: GPU, TPU),
    peak_rss_mb (host), device, platform, builder, jax_version

    python benchmarks/accelerator.py --json docs/accelerator_gpu.json       # on a GPU machine
    python benchmarks/accelerator.py --dx 0.01 --warmup 0.1 --duration 0.05   # a CPU check

The goal of issue 21 is >= 1e8 particle-steps/s at ~200,000 particles on one H100-class GPU.
On the 2-core CPU machine the finest resolution takes ~60 ms a step: give it a short window.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from _report import report  # benchmarks/_report.py

DX = (0.01, 0.005, 0.0025)


def _one(dx: float, warmup: float, duration: float, dtype: str) -> dict:
    """In this process: the throughput row of benchmarks/throughput.py plus device memory."""
    # isort: off
    import jaxslosh  # noqa: F401  (before jax: log level, cache)
    import jax
    # isort: on
    from throughput import measure  # benchmarks/throughput.py

    row = measure(dx, warmup, duration, dtype, numba=False)[0]
    device = jax.devices()[0]
    stats = device.memory_stats() or {}
    row.update(device_peak_bytes=stats.get("peak_bytes_in_use"), platform=device.platform,
               device_kind=device.device_kind, builder=row.pop("neighbors"),
               jax_version=jax.__version__)
    row.pop("code", None)
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dx", type=float, nargs="+", default=list(DX))
    p.add_argument("--warmup", type=float, default=0.5, help="simulated seconds, untimed")
    p.add_argument("--duration", type=float, default=0.2, help="simulated seconds timed")
    p.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    p.add_argument("--json", help="also write all rows to this JSON file")
    p.add_argument("--_one", type=float, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args._one is not None:
        print(json.dumps(_one(args._one, args.warmup, args.duration, args.dtype)))
        return

    def rows():
        for dx in args.dx:
            cmd = [sys.executable, __file__, "--_one", str(dx), "--warmup", str(args.warmup),
                   "--duration", str(args.duration), "--dtype", args.dtype]
            done = subprocess.run(cmd, capture_output=True, text=True,
                                  cwd=Path(__file__).parent)
            if done.returncode != 0:
                sys.exit(f"dx = {dx} failed:\n{done.stderr[-3000:]}")
            yield json.loads(done.stdout.strip().splitlines()[-1])

    report(rows(), args.json)


if __name__ == "__main__":
    main()
