"""float32 against float64, and the time step, on the 10 s Faltinsen scene (issue 8).

Runs configs/faltinsen_T1.3.toml (default dx = 0.02, 10 s) in float64 at numerics.cfl = 0.25
(the reference) and in float32 at each --cfl, and prints one JSON line per run and a summary:
RMS error and correlation against the Faltinsen record (0-9.9 s), the largest and the RMS
difference of the probe series from the float64 run, wall time, steps, neighbour
reallocations. Written to docs/precision.json with --json.

    python benchmarks/precision.py                        # dx 0.02, cfl 0.25 and 0.35
    python benchmarks/precision.py --dx 0.04 --cfl 0.25 0.35 0.45

Finished runs in --out (same resolved scene) are reused.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import jaxslosh
from jaxslosh.output.records import compare, load_record, resolve_record
from jaxslosh.output.results import load_if_complete

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "faltinsen_T1.3.toml"


def one(dx: float, dtype: str, cfl: float, out: Path) -> dict:
    scene = jaxslosh.load_scene(CONFIG, {"numerics.dx": dx, "numerics.dtype": dtype,
                                         "numerics.cfl": cfl, "run.snapshot_interval": 0.0})
    run_dir = out / f"dx{dx:g}_{dtype}_cfl{cfl:g}"
    res = load_if_complete(run_dir, scene)
    if res is None:
        res = jaxslosh.run(scene, out=run_dir, progress=False, plot=False)
    t_rec, eta_rec = load_record(resolve_record(scene.record.file, scene.source))
    fit = compare(res.probe_time, res.elevation[:, 0], t_rec, eta_rec,
                  t_end=scene.record.t_end)
    return dict(dx=dx, dtype=dtype, cfl=cfl, dt=float(res.attrs["dt"]),
                steps=int(res.attrs["steps"]), wall_s=float(res.attrs["wall_time_s"]),
                rms_vs_record=fit["rms"], corr_vs_record=fit["correlation"],
                max_density_error=float(np.max(res.health["max_density_error"])),
                neighbor_reallocations=int(res.attrs["neighbor_reallocations"]),
                _time=res.probe_time, _eta=res.elevation[:, 0])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.02)
    ap.add_argument("--cfl", type=float, nargs="+", default=[0.25, 0.35])
    ap.add_argument("--out", default="runs/precision")
    ap.add_argument("--json", action="store_true", help="also write docs/precision.json")
    args = ap.parse_args(argv)
    out = Path(args.out)
    reference = one(args.dx, "float64", 0.25, out)
    rows = [reference] + [one(args.dx, "float32", c, out) for c in args.cfl]
    for r in rows:
        diff = r["_eta"] - np.interp(r["_time"], reference["_time"], reference["_eta"])
        r["max_diff_vs_float64_m"] = float(np.max(np.abs(diff)))
        r["rms_diff_vs_float64_m"] = float(np.sqrt(np.mean(diff**2)))
    clean = [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows]
    for r in clean:
        print(json.dumps(r), flush=True)
    if args.json:
        path = ROOT / "docs" / "precision.json"
        path.write_text(json.dumps(clean, indent=1) + "\n")
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
