"""How long bad input takes to be rejected, from the shell: ``python -m jaxslosh run`` on
broken scenes and command lines, wall time from process start to the one-line error (Python
start and imports included). The issue asks for "under a few seconds"; the tests check the
message and that no compute starts, never the time (shared machines are noisy).

    python benchmarks/bad_input.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CONFIG = Path(__file__).parents[1] / "configs" / "faltinsen_T1.3.toml"
CASES = [
    ("unknown key", ["--set", "tank.lenght=1.0"]),
    ("wrong type", ["--set", 'numerics.dx="fine"']),
    ("impossible geometry", ["--set", "fluid.depth=2.0"]),
    ("unstable dt", ["--set", "numerics.dt=0.01"]),
    ("dx too coarse", ["--set", "numerics.dx=0.3"]),
    ("probe outside", ["--set", "probes.x=[2.5]"]),
    ("sensor off the walls", ["--set", "sensors.positions=[[0.5, 0.5]]"]),
    ("missing record", ["--set", 'record.file="nothere.csv"']),
    ("bad option", ["--frobnicate"]),
]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        print(f"{'case':22s} {'median s':>9s}  message")
        for label, extra in CASES:
            times = []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                done = subprocess.run([sys.executable, "-m", "jaxslosh", "run", str(CONFIG),
                                       "--out", tmp, *extra], capture_output=True, text=True)
                times.append(time.perf_counter() - t0)
                assert done.returncode == 2, done.stderr
            print(f"{label:22s} {statistics.median(times):9.2f}  {done.stderr.strip()}")


if __name__ == "__main__":
    main()
