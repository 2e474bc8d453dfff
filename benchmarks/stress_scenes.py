"""Run the stress scenes of configs/stress/ with today's defaults and report how each ended.

Each scene runs as its file says (the base scene; ``--sweeps`` runs the `[sweep]` of the files
that have one instead), one after the other, and gives a row: status (completed, or the run's
stop message), the sound speed it ran with, the largest liquid density error, the largest
|v| / c0, particles across a wall line and lost, and the wall time. The 50 s ceiling case has
its own benchmark (benchmarks/ceiling_case.py) and is left out unless named.

    python benchmarks/stress_scenes.py [--only shallow_bore low_fill ...] [--sweeps]
        [--set KEY=VALUE ...] [--out runs/stress] [--json docs/stress_scenes.json]

Each row also gives the walls' elastic contacts (numerics.wall_contact) and the sound-speed
changes (t, c0 before, c0 after) of a run that went on with a higher c0 after a stop on weak
compressibility (run.sound_speed_raises). Measured figures: docs/reliability.md,
docs/stress_scenes.json.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import jaxslosh
from jaxslosh.scene import parse_override

sys.path.insert(0, str(Path(__file__).parent))
from _report import report  # noqa: E402

STRESS = Path(__file__).parents[1] / "configs" / "stress"
SCENES = ("resonance", "large_surge", "pitch", "low_fill", "high_fill", "shallow_bore",
          "shallow_jets")


def stress_run(name: str, out: Path, overrides: dict, sweeps: bool = False) -> dict:
    """One stress scene (its base scene, or its [sweep] with ``sweeps``) and how it ended."""
    scene = jaxslosh.load_scene(STRESS / f"{name}.toml",
                                overrides if sweeps else {**overrides, "sweep": None})
    t0 = time.perf_counter()
    try:
        if scene.sweep is not None:
            res = jaxslosh.sweep(scene, out=out / name, progress=False, plot=False)
        else:
            res = jaxslosh.run(scene, out=out / name, progress=False, plot=False)
        status = "completed"
    except (jaxslosh.SimulationError, jaxslosh.SweepError) as exc:
        res = jaxslosh.load_results(out / name)
        status = f"failed: {exc}"
    wall = time.perf_counter() - t0
    health = res.health

    def largest(key):
        return float(np.nanmax(np.asarray(health[key], float)))

    return dict(scene=name, status=status, sound_speed=float(scene.sound_speed),
                speed_scale=float(scene.speed_scale), dx=scene.numerics.dx,
                duration=scene.run.duration, max_density_error=largest("max_density_error"),
                max_mach=largest("max_mach"), particles_outside=int(largest("particles_outside")),
                particles_lost=int(largest("particles_lost")),
                wall_contacts=int(largest("wall_contacts")),
                sound_speed_changes=np.asarray(res.attrs.get("sound_speed_changes",
                                                             np.zeros((0, 3)))).tolist(),
                wall_s=round(wall, 1))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", default=list(SCENES),
                    help="scene names in configs/stress/ (default: all but ceiling_50s)")
    ap.add_argument("--sweeps", action="store_true", help="run each file's [sweep]")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="scene-key override of every scene (repeatable)")
    ap.add_argument("--out", default="runs/stress")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    overrides = dict(parse_override(o) for o in args.set)
    report((stress_run(n, Path(args.out), overrides, args.sweeps) for n in args.only),
           args.json)


if __name__ == "__main__":
    main()
