"""Speed against accuracy: every model on the Faltinsen scene, and SPH convergence against
linear theory on a small-amplitude scene. ``jaxslosh chart speed-accuracy`` writes
``DIR/speed_accuracy.png`` and ``DIR/speed_accuracy.csv``.

Panel (a), (b): configs/faltinsen_T1.3.toml with each model (linear, second-order, SPH at
each dx) as one point: wall time of the run (log axis, compilation included: what a user
waits) against the RMS error and the correlation to the digitized record over 0-9.9 s. The
peer's front (PySPH 1.0b2's own example of this scene, measured on a 2-core machine with
OpenMP) is drawn on the same axes.

Panel (c): configs/small_amplitude.toml (A / l = 0.002, omega = 0.7 omega1), or any scene given
as ``reference`` (any motion: harmonic, heave, a record, an irregular sea), where linear
theory is the reference: the RMS difference of the SPH probe series from linear theory,
relative to the RMS of linear theory, against dx on log-log axes, with the observed order of
convergence from a least-squares fit.

Panel (d): configs/spheric_test10_lateral_water.toml (SPHERIC Test 10, the measured roll
record, sensor 1) at each ``impact_dx``: wall time against the impact-pressure error, two
measures: the RMS of the 1 ms block-mean series against the record (mbar), and each
impact's peak (1 ms block max) against the 100-run band, |peak - band mean| / band sd
averaged over the four impacts (below 1: inside the band on average; a missed impact counts
as its band mean over its sd).

Runs are kept under DIR/runs/ and reused when their results.h5 completed with the same
resolved scene, so the chart can be re-drawn or extended without recomputing.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from jaxslosh.output.records import compare, load_record, resolve_record
from jaxslosh.output.results import load_if_complete
from jaxslosh.scene import Scene, load_scene

__all__ = ["speed_accuracy", "PEER_PYSPH"]

CONFIGS = Path(__file__).parents[2] / "configs"   # the checkout's configs/
# PySPH 1.0b2, its own example of the Faltinsen scene, 2-core machine with OpenMP (issue 3).
PEER_PYSPH = dict(dx=(0.04, 0.02, 0.01), wall_s=(28.0, 125.0, 896.0), rms=(0.041, 0.028, 0.024),
                  correlation=(0.814, 0.899, 0.928))


def _config(name: str) -> Path:
    local = Path("configs") / name
    return local if local.is_file() else CONFIGS / name


def _run_cached(scene: Scene, out: Path, progress: bool):
    import jaxslosh

    return load_if_complete(out, scene) or jaxslosh.run(scene, out=out, progress=progress,
                                                        plot=False)


def speed_accuracy(out: str | Path = "runs/chart", dx=(0.04, 0.03, 0.02, 0.015, 0.01),
                   small_dx=(0.04, 0.03, 0.02, 0.015), progress: bool = True,
                   reference: str | Path | None = None, impact_dx=(0.008, 0.006, 0.004),
                   impact_overrides: dict | None = None, overrides: dict | None = None):
    """Run (or reuse) every point, write the PNG and CSV; returns (png, csv, rows, order).
    ``reference`` is the scene file of panel (c) (default configs/small_amplitude.toml);
    ``impact_dx`` the resolutions of panel (d), SPHERIC Test 10 (empty: no panel d; on 2
    cores dx = 0.008 / 0.006 / 0.004 take about 5 / 10 / 45 minutes), ``impact_overrides``
    further scene-key overrides of its scene (e.g. ``{"numerics.mach": 0.05}``), and
    ``overrides`` scene-key overrides of every scene of the chart (e.g.
    ``{"numerics.kernel": "gaussian"}``: the kernel of the releases before 2026-12-20)."""
    overrides = dict(overrides or {})
    out = Path(out)
    rows = []
    falt = load_scene(_config("faltinsen_T1.3.toml"), overrides)
    t_r, e_r = load_record(resolve_record(falt.record.file, falt.source))
    cases = [("linear", None), ("second_order", None)] + [("sph", d) for d in dx]
    for model, d in cases:
        over = {"model": model} if d is None else {"numerics.dx": d}
        scene = load_scene(_config("faltinsen_T1.3.toml"), {**overrides, **over})
        tag = model if d is None else f"sph_dx{d:g}"
        res = _run_cached(scene, out / "runs" / tag, progress)
        m = compare(res.probe_time, res.elevation[:, 0], t_r, e_r, 0.0, 9.9)
        rows.append(dict(panel="faltinsen", model=model, dx=d or "",
                         particles=int(res.attrs.get("n_fluid", 0)),
                         wall_time_s=float(res.attrs["wall_time_s"]), rms_m=m["rms"],
                         correlation=m["correlation"], error_vs_linear="",
                         block_mean_rms_pa="", peak_error_sd=""))
    small_path = _config("small_amplitude.toml") if reference is None else Path(reference)
    small = load_scene(small_path, {**overrides, "sweep": None})
    prefix = "small" if reference is None else small.name
    small_lin = _run_cached(small.replace(model="linear"), out / "runs" / f"{prefix}_linear",
                            progress)
    ref = small_lin.elevation[:, 0]
    errors = []
    for d in small_dx:
        scene = small.replace(model="sph", **{"numerics.dx": d})
        res = _run_cached(scene, out / "runs" / f"{prefix}_sph_dx{d:g}", progress)
        err = float(np.sqrt(np.mean((res.elevation[:, 0] - ref) ** 2)) /
                    np.sqrt(np.mean(ref**2)))
        errors.append(err)
        rows.append(dict(panel="small_amplitude", model="sph", dx=d,
                         particles=int(res.attrs.get("n_fluid", 0)),
                         wall_time_s=float(res.attrs["wall_time_s"]), rms_m="",
                         correlation="", error_vs_linear=err, block_mean_rms_pa="",
                         peak_error_sd=""))
    for d in impact_dx:
        rows.append(_impact_point(d, out / "runs" / f"test10_dx{d:g}", progress,
                                  {**overrides, **(impact_overrides or {})}))
    order = float(np.polyfit(np.log(small_dx), np.log(errors), 1)[0]) if len(small_dx) > 1 \
        else math.nan
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "speed_accuracy.csv"
    with csv_path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    title = ("(c) small amplitude (A/l = 0.002, 0.7 omega1)" if reference is None else
             f"(c) {small.name}: SPH against linear theory")
    png = _draw(out / "speed_accuracy.png", rows, small_dx, errors, order, title)
    return png, csv_path, rows, order


def _impact_point(dx: float, out: Path, progress: bool, overrides: dict) -> dict:
    """Panel (d)'s row: SPHERIC Test 10 at ``dx`` against its record
    (:func:`jaxslosh.studies.impacts.compare_with_record`)."""
    from jaxslosh.studies.impacts import compare_with_record

    scene = load_scene(_config("spheric_test10_lateral_water.toml"),
                       {**overrides, "numerics.dx": dx})
    res = _run_cached(scene, out, progress)
    comparison = compare_with_record(res)
    misses = [abs((r["peak_pa"] if np.isfinite(r["peak_pa"]) else 0.0) - r["band_mean_pa"])
              / r["band_sd_pa"] for r in comparison.rows]
    return dict(panel="spheric_test10", model="sph", dx=dx,
                particles=int(res.attrs.get("n_fluid", 0)),
                wall_time_s=float(res.attrs["wall_time_s"]), rms_m="", correlation="",
                error_vs_linear="", block_mean_rms_pa=comparison.block_mean_rms,
                peak_error_sd=float(np.mean(misses)))


def _draw(png: Path, rows, small_dx, errors, order, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    impacts = [r for r in rows if r["panel"] == "spheric_test10"]
    fig, axes = plt.subplots(1, 4 if impacts else 3, figsize=(20 if impacts else 15, 4.4))
    falt = [r for r in rows if r["panel"] == "faltinsen"]
    sph = [r for r in falt if r["model"] == "sph"]
    for ax, key, label in ((axes[0], "rms_m", "RMS error to record (m)"),
                           (axes[1], "correlation", "correlation with record")):
        ax.plot([r["wall_time_s"] for r in sph], [r[key] for r in sph], "o-", color="C0",
                label="jaxslosh SPH")
        for r in sph:
            ax.annotate(f"dx={r['dx']:g}", (r["wall_time_s"], r[key]), fontsize=7,
                        xytext=(4, 4), textcoords="offset points")
        for r, mk, c in zip([r for r in falt if r["model"] != "sph"], "s^", ("C2", "C3"),
                            strict=True):
            ax.plot(r["wall_time_s"], r[key], mk, color=c, ms=8,
                    label=f"jaxslosh {r['model'].replace('_', '-')}")
        peer = PEER_PYSPH["rms" if key == "rms_m" else "correlation"]
        ax.plot(PEER_PYSPH["wall_s"], peer, "x--", color="0.4", label="PySPH 1.0b2 (2-core)")
        for t, v, d in zip(PEER_PYSPH["wall_s"], peer, PEER_PYSPH["dx"], strict=True):
            ax.annotate(f"dx={d:g}", (t, v), fontsize=7, color="0.4", xytext=(4, -10),
                        textcoords="offset points")
        ax.set_xscale("log")
        ax.set_xlabel("wall time (s), 2 CPU cores")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_title("(a) Faltinsen T = 1.3 s: accuracy")
    axes[1].set_title("(b) Faltinsen T = 1.3 s: correlation")
    axes[0].legend(fontsize=8)
    ax = axes[2]
    ax.loglog(small_dx, errors, "o-", label="SPH vs linear theory")
    if len(small_dx) > 1:
        fit = np.exp(np.polyval(np.polyfit(np.log(small_dx), np.log(errors), 1),
                                np.log(small_dx)))
        ax.loglog(small_dx, fit, "--", color="0.5", label=f"observed order {order:.2f}")
    ax.set_xlabel("dx (m)")
    ax.set_ylabel("relative RMS difference from linear")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    if impacts:
        ax = axes[3]
        wall = [r["wall_time_s"] for r in impacts]
        ax.plot(wall, [r["block_mean_rms_pa"] / 100 for r in impacts], "o-", color="C0",
                label="block-mean RMS vs record (mbar)")
        ax.set_ylabel("block-mean RMS (mbar)")
        twin = ax.twinx()
        twin.plot(wall, [r["peak_error_sd"] for r in impacts], "s--", color="C1",
                  label="|peak - band mean| / sd (mean of 4)")
        twin.axhline(1.0, color="C1", lw=0.6, ls=":")
        twin.set_ylabel("peak error (band sd)")
        for r in impacts:
            ax.annotate(f"dx={r['dx']:g}", (r["wall_time_s"], r["block_mean_rms_pa"] / 100),
                        fontsize=7, xytext=(4, 4), textcoords="offset points")
        ax.set_xscale("log")
        ax.set_xlabel("wall time (s), 2 CPU cores")
        ax.set_title("(d) SPHERIC Test 10, sensor 1: impact pressure", fontsize=9)
        lines = ax.get_legend_handles_labels()
        more = twin.get_legend_handles_labels()
        ax.legend(lines[0] + more[0], lines[1] + more[1], fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png
