"""SPHERIC Test 10 as a small ensemble: the scene of configs/spheric_test10_lateral_water.toml
swept over the roll record's amplitude (``motion.scale``, default 0.99 / 0.995 / 1.005 /
1.01: within what the record's digitisation and the rig's repeatability allow), one batch,
and each case's impacts against the 100-run band (benchmarks/spheric_impacts.py's metrics:
arrival, 1 ms block-max peak, plateau 0.1-0.2 s after; the block-mean RMS and the
pre-impact swing), then per impact the ensemble's mean and spread.

Why: single runs' block-max peaks at dx = 0.006 move by up to 2x between runs that differ in
round-off (docs/validation.md), so one run's count of peaks inside the band says little; the
ensemble's mean peak and its spread, like the experiment's 100 runs, are what to compare.

    python benchmarks/spheric_ensemble.py [--dx 0.006] [--scales ...] [--set KEY=VALUE]
                                          [--out DIR] [--reuse] [--json FILE]

``--reuse`` analyses the sweep already in --out (a completed one). The spray rule before
2026-12-20's change: ``--set numerics.spray_rejoin=hold``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import jaxslosh
from jaxslosh.scene import scene_to_toml

sys.path.insert(0, str(Path(__file__).parent))
from _report import report  # noqa: E402
from spheric_impacts import BAND_MEAN, BAND_SD, CONFIG, measured, metrics  # noqa: E402

from jaxslosh.studies.impacts import series_rms  # noqa: E402


def ensemble_scene_text(dx: float, scales: list[float], overrides: list[str]) -> str:
    scene = jaxslosh.load_scene(CONFIG, [f"numerics.dx={dx}", *overrides])
    body = scene_to_toml(scene).replace(f'name = "{scene.name}"',
                                        'name = "spheric_test10_ensemble"')
    return body + f'\n[sweep]\nmode = "grid"\n"motion.scale" = {list(scales)}\n'


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dx", type=float, default=0.006)
    ap.add_argument("--scales", type=float, nargs="+", default=[0.99, 0.995, 1.005, 1.01])
    ap.add_argument("--out", default="runs/spheric_ensemble")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="scene-key override of every member, e.g. numerics.spray_rejoin=hold")
    ap.add_argument("--reuse", action="store_true")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    out = Path(args.out)
    t0 = time.perf_counter()
    if not (args.reuse and (out / "results.h5").is_file()):
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "ensemble.toml"
            path.write_text(ensemble_scene_text(args.dx, args.scales, args.set))
            jaxslosh.sweep(jaxslosh.load_scene(path), out=out, progress=False, plot=False)
    res = jaxslosh.load_results(out)
    t_rec, mean_rec, _ = measured()
    rows = []
    for k, label in enumerate(res.labels):
        m = metrics(res.time, res.mean_pressure[k, :, 0], res.peak_pressure[k, :, 0])
        rows.append(dict(case=label, status=str(res.cases["status"][k]),
                         max_density_error=float(np.max(res.health["max_density_error"][k])),
                         particles_lost=int(np.max(res.health["particles_lost"][k])),
                         block_mean_rms_pa=series_rms(res.time, res.mean_pressure[k, :, 0],
                                                      t_rec, mean_rec), **m))
    complete = [r for r in rows if len(r["peak_pa"]) == 4]
    summary = dict(case="ensemble", dx=args.dx, scales=args.scales, overrides=args.set,
                   members=len(rows),
                   members_with_four_impacts=len(complete),
                   wall_s=round(time.perf_counter() - t0, 1))
    if complete:
        peaks = np.array([r["peak_pa"] for r in complete])
        arrivals = np.array([r["arrival_s"] for r in complete])
        plateaus = np.array([r["plateau_pa"] for r in complete])
        summary.update(
            peak_mean_pa=peaks.mean(0).tolist(), peak_sd_pa=peaks.std(0, ddof=1).tolist()
            if len(complete) > 1 else None,
            peak_median_pa=np.median(peaks, 0).tolist(),
            mean_peak_inside_band=(np.abs(peaks.mean(0) - BAND_MEAN) <= BAND_SD).tolist(),
            members_inside_band=(np.abs(peaks - BAND_MEAN) <= BAND_SD).sum(0).tolist(),
            arrival_mean_s=arrivals.mean(0).tolist(), plateau_mean_pa=plateaus.mean(0).tolist(),
            block_mean_rms_pa=float(np.mean([r["block_mean_rms_pa"] for r in complete])),
            swing_pa=float(np.mean([r["swing_pa"] for r in complete])),
            max_density_error=max(r["max_density_error"] for r in rows),
            particles_lost=max(r["particles_lost"] for r in rows))
    report(rows + [summary], args.json)


if __name__ == "__main__":
    main()
