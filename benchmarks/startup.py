"""Start-up and compile time of a short job, today's code side by side with an earlier
commit's, in one invocation.

Most of a short run's wall time, and most of the test suite's, is fixed cost: importing the
packages and compiling the step. Each round runs, in fresh processes, for the baseline commit
(checked out into a temporary git worktree, imported from there) and for this checkout, one
after the other (the rounds alternate the order, so the machine's drift falls on both alike):

- ``import``: ``python -c "import jaxslosh.engine.program"`` (the engine and what it
  imports), wall seconds;
- ``run``: ``jaxslosh run configs/faltinsen_T1.3.toml --set numerics.dx=0.06 --set
  run.duration=0.5`` (the CI's smoke run), wall seconds of the whole process;
- ``sweep``: ``jaxslosh sweep configs/cuiliu_coupled.toml --set numerics.dx=0.08 --set
  run.duration=0.1`` (the suite's CLI sweep: 5 cases over the 2 host devices, two compiled
  batches), wall seconds;
- for ``run`` and ``sweep``, the XLA compile seconds of the step's program (``batch_chunk``,
  summed over its compilations) and of everything else, from ``JAX_LOG_COMPILES``.

Prints one JSON line per process and the ratios of the medians (this checkout over the
baseline).

    python benchmarks/startup.py [--baseline e3189b0] [--rounds 2] [--json FILE]

The default baseline, e3189b0, is the last commit before jax-md was imported lazily and the
forward interval traced the step once (2026-12-21).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _baseline import baseline_worktree, sides  # benchmarks/_baseline.py
from _report import report  # benchmarks/_report.py

JOBS = {
    "import": ["-c", "import jaxslosh.engine.program"],
    "run": ["-m", "jaxslosh", "run", "configs/faltinsen_T1.3.toml", "--set", "numerics.dx=0.06",
            "--set", "run.duration=0.5", "--no-plot", "--quiet"],
    "sweep": ["-m", "jaxslosh", "sweep", "configs/cuiliu_coupled.toml", "--set",
              "numerics.dx=0.08", "--set", "run.duration=0.1", "--no-plot", "--quiet"],
}
COMPILED = re.compile(r"Finished XLA compilation of jit\((\w+)\) in ([0-9.]+) sec")


def _job(tree: Path, name: str, out: Path) -> dict:
    args = list(JOBS[name])
    if name != "import":
        args += ["--out", str(out / name)]
    env = {**os.environ, "PYTHONPATH": str(tree), "JAX_LOG_COMPILES": "1"}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, *args], cwd=tree, env=env, capture_output=True,
                          text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{tree}: {name} failed:\n{proc.stderr[-2000:]}")
    step = other = 0.0
    for fn, seconds in COMPILED.findall(proc.stderr):
        if fn == "batch_chunk":
            step += float(seconds)
        else:
            other += float(seconds)
    return dict(job=name, wall_s=round(wall, 2), step_compile_s=round(step, 2),
                other_compile_s=round(other, 2))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", default="e3189b0")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    rows = []
    with baseline_worktree(args.baseline) as base, tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for side, tree in sides(base, r):
                for name in JOBS:
                    row = dict(side=side, round=r, **_job(tree, name, Path(tmp) / side))
                    rows.append(row)
                    report([row])

    def median(side, name, key):
        return round(statistics.median(r[key] for r in rows
                                       if r["side"] == side and r["job"] == name), 2)

    summary = {"benchmark": "startup", "baseline": args.baseline, "machine": os.uname().nodename,
               "date": time.strftime("%Y-%m-%d")}
    for name in JOBS:
        for key in ("wall_s", "step_compile_s"):
            b, t = median("baseline", name, key), median("today", name, key)
            summary[f"{name}_{key}"] = [b, t]
            if b > 0:
                summary[f"{name}_{key}_ratio"] = round(t / b, 3)
    report([summary])
    if args.json:
        Path(args.json).write_text(json.dumps([*rows, summary], indent=1) + "\n")


if __name__ == "__main__":
    main()
