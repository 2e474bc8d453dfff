"""Today's step side by side with an earlier commit's, in one invocation (issue 21's "shown
side by side with today's step"): each round runs ``benchmarks/throughput.py`` of the
baseline commit (checked out into a temporary git worktree, imported from there) and of this
checkout, one after the other in fresh processes, with the same arguments; the rounds
alternate the order, so the machine's drift (10-30 % from minute to minute on a shared
machine) falls on both alike. Prints one JSON line per run and, per --dx, the ratio of the
best rates (this checkout over the baseline).

Each side times its own default step for throughput (``throughput.py``'s defaults: the
Faltinsen scene after 1 s of sloshing, 1 s timed, rebuilds included, no density diffusion);
features added since the baseline (the spray rule's support test, the walls' contact, the
C1 kernel) are in this checkout's figure, as a user gets them.

    python benchmarks/throughput_against.py [--baseline 03a8493] [--dx 0.01] [--rounds 2]
        [--args "--density-diffusion antuono"] [--json FILE]

``--args`` passes further options to both sides' throughput.py (the baseline's must know
them: 03a8493's has no --density-diffusion).

The default baseline, 03a8493, is the last commit of 2026-12-13: the step issue 21 was filed
against (3.0 M particle-steps/s at dx = 0.01 on the machine of that day).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

from _baseline import baseline_worktree, sides  # benchmarks/_baseline.py
from _report import report  # benchmarks/_report.py


def _run(tree: Path, dx: float, extra: list[str]) -> dict:
    """One throughput.py run of the code in ``tree`` (its own script, its own package)."""
    with tempfile.NamedTemporaryFile(suffix=".json") as out:
        env = {**os.environ, "PYTHONPATH": str(tree)}
        subprocess.run([sys.executable, str(tree / "benchmarks" / "throughput.py"), "--dx",
                        str(dx), "--no-numba", "--json", out.name, *extra],
                       cwd=tree, env=env, check=True, stdout=subprocess.DEVNULL)
        text = Path(out.name).read_text()
    rows = json.loads(text) if text.strip() else []          # _report.report's list
    if not rows:
        raise SystemExit(f"{tree}: throughput.py wrote no row")
    return rows[0]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline", default="03a8493", help="git commit to compare against")
    p.add_argument("--dx", type=float, nargs="+", default=[0.01])
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--args", default="", help="more throughput.py options, for both sides")
    p.add_argument("--json")
    args = p.parse_args()
    with baseline_worktree(args.baseline) as base:
        rows = []
        for dx in args.dx:
            best: dict[str, float] = {}
            for k in range(args.rounds):
                for side, tree in sides(base, k):
                    row = _run(tree, dx, shlex.split(args.args))
                    rows.append(dict(side=side, commit=args.baseline if side == "baseline"
                                     else "checkout", round=k, args=args.args, **row))
                    print(json.dumps(rows[-1]), flush=True)
                    best[side] = max(best.get(side, 0.0), row["particle_steps_per_s"])
            rows.append(dict(dx=dx, baseline=args.baseline, args=args.args,
                             baseline_particle_steps_per_s=best["baseline"],
                             today_particle_steps_per_s=best["today"],
                             ratio=best["today"] / best["baseline"]))
    report([r for r in rows if "ratio" in r])     # the runs' rows were printed as they came
    if args.json:                                   # every run's row, then the ratios
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
