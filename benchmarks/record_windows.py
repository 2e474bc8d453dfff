"""Where in time a run misses its elevation record: the RMS error in each window of the record,
and the time shift of the run that fits the record best.

For each completed run directory (``jaxslosh run ... --out DIR``) whose scene has a [record],
compares the record's probe with the run's, as ``jaxslosh run`` does for the whole record
(:func:`jaxslosh.output.records.compare`), over consecutive windows (default 1 s). A modal run
of the same scene beside an SPH run tells the two sources of misfit apart: where both miss the
record alike, it is the input (the tank's motion, the record's time origin), not the model.

    python benchmarks/record_windows.py runs/falt_sph runs/falt_second_order [--window 1]
        [--shift-from 0.5] [--json out.json]

Measured on the Faltinsen scene on 2026-12-20 (docs/validation.md): in the first second SPH
and second-order modal theory miss the record by the same 22-24 mm RMS, both leading it by
about 0.1 s over the first half period.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import jaxslosh
from jaxslosh.output.records import compare, load_record, resolve_record
from jaxslosh.scene import scene_from_toml

sys.path.insert(0, str(Path(__file__).parent))
from _report import report  # noqa: E402

SHIFTS = np.arange(-0.15, 0.1501, 0.005)   # the time shifts tried (s)


def windows(run_dir: str, window: float = 1.0, shift_from: float = 0.5,
            shifts=SHIFTS) -> dict:
    """The windowed RMS errors (m) of ``run_dir``'s record probe, its whole-record RMS and
    correlation, and the time shift s (run time + s against the record; s > 0: the run leads)
    minimising the RMS over [shift_from, t_end]."""
    res = jaxslosh.load_results(run_dir)
    scene = scene_from_toml(res.attrs["config_toml"])
    if scene.record is None:
        raise SystemExit(f"{run_dir}: its scene has no [record] to compare with")
    t_r, e_r = load_record(resolve_record(scene.record.file, scene.source))
    t, e = res.probe_time, res.elevation[:, scene.record.probe]
    t_end = scene.record.t_end if scene.record.t_end is not None else float(t_r[-1])
    edges = np.arange(0.0, t_end + 1e-9, window)
    per_window = [compare(t, e, t_r, e_r, a, min(a + window, t_end))["rms"]
                  for a in edges[:-1]] + ([compare(t, e, t_r, e_r, edges[-1], t_end)["rms"]]
                                          if t_end - edges[-1] > 0.1 * window else [])
    fits = [(compare(t + s, e, t_r, e_r, shift_from, t_end)["rms"], float(s)) for s in shifts]
    best_rms, best_shift = min(fits)
    whole = compare(t, e, t_r, e_r, 0.0, t_end)
    return dict(run=str(run_dir), model=scene.model,
                dx=scene.numerics.dx if scene.model == "sph" else None, window_s=window,
                window_rms_m=[float(x) for x in per_window], rms_m=whole["rms"],
                correlation=whole["correlation"], best_shift_s=best_shift,
                best_shift_rms_m=float(best_rms), shift_from_s=shift_from)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="completed run directories")
    ap.add_argument("--window", type=float, default=1.0, help="window length (s)")
    ap.add_argument("--shift-from", type=float, default=0.5,
                    help="the best shift is fitted from this time on (s)")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    report((windows(r, args.window, args.shift_from) for r in args.runs), args.json)


if __name__ == "__main__":
    main()
