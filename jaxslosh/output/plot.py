"""Plots of a run: probe elevation (against a measured record, with RMS error and correlation
in the legend), sensor pressures and, where the scene has a [pressure_record], its impacts
against the measured ones and their repeated-run band. Written as PNG next to results.h5."""

from __future__ import annotations

import tomllib
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxslosh.output.records import compare, load_record, resolve_record  # noqa: E402
from jaxslosh.output.results import load_results  # noqa: E402

__all__ = ["plot_results", "plot_sweep", "record_of"]


def record_of(results, record: str | None = None):
    """(path, probe index, t_start, t_end) of the record to compare with: the given CSV, else
    the scene's [record] table; None if neither."""
    scene = tomllib.loads(results.attrs["config_toml"])
    rec = scene.get("record", {})
    if record is not None:
        return Path(record), int(rec.get("probe", 0)), 0.0, None
    if not rec.get("file"):
        return None
    source = results.attrs.get("scene_source") or None
    path = resolve_record(rec["file"], source)
    return path, int(rec.get("probe", 0)), float(rec.get("t_start", 0.0)), rec.get("t_end")


def plot_results(run_dir: str | Path, record: str | None = None, out: str | Path | None = None
                 ) -> tuple[Path, dict | None]:
    """Plot ``run_dir/results.h5``; returns (PNG path, metrics against the record or None)."""
    res = load_results(run_dir)
    run_dir = res.path.parent
    rec = record_of(res, record)
    metrics = None
    impacts = _impact_comparison(res)
    n_panels = (2 if res.pressure.shape[1] else 1) + (impacts is not None)
    fig, axes = plt.subplots(n_panels, 1, figsize=(10, 3.6 * n_panels), sharex=True,
                             squeeze=False)
    ax = axes[0, 0]
    for p, x in enumerate(res.probe_x):
        ax.plot(res.probe_time, res.elevation[:, p], lw=1.3,
                label=f"jaxslosh {res.attrs.get('model', 'sph')}, probe x = {x:g} m")
    if rec is not None:
        path, probe, t0, t1 = rec
        t_r, e_r = load_record(path)
        metrics = compare(res.probe_time, res.elevation[:, probe], t_r, e_r, t0, t1)
        ax.plot(t_r, e_r, "k.", ms=4,
                label=f"record {path.name}: RMS {metrics['rms'] * 1000:.1f} mm, "
                      f"r = {metrics['correlation']:.3f}")
    ax.axhline(0.0, color="0.7", lw=0.6)
    ax.set_ylabel("elevation (m)")
    ax.set_title(f"{res.attrs.get('name', '')}: dx = {_spacing(res)}, "
                 f"{res.attrs.get('n_fluid', '?')} fluid particles, status {res.status[:40]}")
    ax.legend(loc="upper left", fontsize=8)
    if res.pressure.shape[1]:
        ax2 = axes[1, 0]
        for s, (x, z) in enumerate(res.sensor_position):
            ax2.plot(res.sensor_time, res.pressure[:, s] / 1000.0, lw=1.0,
                     label=f"sensor ({x:g}, {z:g}) m")
        ax2.set_ylabel("pressure (kPa)")
        ax2.legend(loc="upper left", fontsize=8)
    if impacts is not None:
        _impact_panel(axes[-1, 0], res, impacts)    # numbers: jaxslosh impacts DIR
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    png = Path(out) if out else run_dir / "probes.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png, metrics


def _impact_comparison(res):
    """The run against its scene's [pressure_record] (None where the scene has none)."""
    from jaxslosh.studies.impacts import compare_with_record, pressure_record_of

    return compare_with_record(res) if pressure_record_of(res) is not None else None


def _impact_panel(ax, res, c) -> None:
    """Block maxima of the record and of the run's sensor, and each impact's repeated-run band
    (mean +- one standard deviation) at the measured arrival; mbar."""
    from jaxslosh.studies.impacts import run_blocks

    k = c.sensor
    t, peak, _ = run_blocks(res, k)
    rec = c.record
    span = (rec.time >= t[0]) & (rec.time <= t[-1])
    x, z = res.sensor_position[k]
    ax.plot(t, peak / 100.0, lw=0.9, color="C3",
            label=f"jaxslosh, sensor ({x:g}, {z:g}) m (block max)")
    ax.plot(rec.time[span], rec.block_max[span] / 100.0, color="k", lw=0.7, alpha=0.8,
            label=f"record {rec.path.name} (block max)")
    rows = [r for r in c.rows if np.isfinite(r["band_mean_pa"])]
    if rows:
        ax.errorbar([r["measured_arrival_s"] for r in rows],
                    [r["band_mean_pa"] / 100.0 for r in rows],
                    yerr=[r["band_sd_pa"] / 100.0 for r in rows], fmt="s", color="C0", ms=5,
                    capsize=4, label="repeated runs: peak mean +- sd")
    inside = sum(r["peak_in_band"] for r in rows)
    errors = [abs(r["arrival_error_s"]) for r in c.rows if np.isfinite(r["arrival_error_s"])]
    ax.set_title(f"impacts: {len(c.simulated)} simulated, {len(c.rows)} measured; peaks in "
                 f"band {inside} / {len(rows)}; largest arrival error "
                 f"{max(errors) if errors else float('nan'):.3f} s; swing "
                 f"{c.swing[0] / 100:.1f} / {c.swing[1] / 100:.1f} mbar", fontsize=9)
    ax.set_ylabel("pressure (mbar)")
    ax.legend(loc="upper left", fontsize=8)


def _spacing(res) -> str:
    s = np.atleast_1d(res.attrs.get("spacing", [np.nan]))
    return f"{float(s[0]):.4g} m"


MAX_PANELS = 8


def plot_sweep(run_dir: str | Path, out: str | Path | None = None, probe: int = 0) -> Path:
    """Plot a sweep's results.h5: one panel per case (shared time axis) for up to 8 cases,
    else the maximum elevation at probe ``probe`` against the first swept key."""
    res = load_results(run_dir)
    run_dir = res.path.parent
    n = len(res.labels)
    if n <= MAX_PANELS:
        fig, axes = plt.subplots(n, 1, figsize=(10, 1.9 * n + 0.8), sharex=True, sharey=True,
                                 squeeze=False)
        for c, ax in enumerate(axes[:, 0]):
            ax.plot(res.time, res.elevation[c, :, probe], lw=1.1)
            ax.axhline(0.0, color="0.7", lw=0.6)
            status = str(res.cases["status"][c])
            ax.set_title(f"({chr(97 + c)}) {res.labels[c]}"
                         + ("" if status == "completed" else f" [{status[:60]}]"),
                         fontsize=9, loc="left")
            ax.set_ylabel("elev. (m)")
        axes[-1, 0].set_xlabel("time (s)")
    else:
        fig, ax = plt.subplots(figsize=(8, 4.5))
        key = next((k for k in res.swept_keys if res.cases[k].dtype.kind == "f"), None)
        x = res.cases[key] if key else np.arange(n)
        ax.plot(x, np.nanmax(res.elevation[:, :, probe], axis=1), "o-",
                label=f"{res.attrs.get('model', 'sph')}: max elevation")
        ax.set_xlabel(key or "case")
        ax.set_ylabel(f"max elevation at x = {res.probe_x[probe]:g} m (m)")
        ax.legend()
    return _finish(fig, f"{res.attrs.get('name', '')}: {n} cases ({res.attrs.get('model', '')})"
                   f", status {res.status[:40]}", Path(out) if out else run_dir / "sweep.png")


def _finish(fig, title: str, png: Path) -> Path:
    """Title, lay out, save at 110 dpi and close a figure; returns the PNG path."""
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def plot_exceedance(run_dir: str | Path, out: str | Path | None = None) -> Path:
    """Plot the ensemble statistics of a sweep (``statistics/`` of its results.h5,
    :mod:`jaxslosh.studies.statistics`): per probe the exceedance probability of the pooled
    crests with the fitted Weibull law, and of each case's largest crest (and each sensor's
    peak) with the fitted GEV law. Writes ``DIR/exceedance.png``."""
    from scipy import stats as st

    res = load_results(run_dir)
    run_dir = res.path.parent
    s = getattr(res, "statistics", None)
    if not s:
        raise ValueError(f"{run_dir}: no ensemble statistics in results.h5 (run "
                         "'jaxslosh stats DIR' first)")
    from jaxslosh.studies.statistics import exceedance

    n_probes = len(res.probe_x)
    n_sensors = s["sensors/peak"].shape[1]
    panels = n_probes + (1 if n_sensors else 0)
    fig, axes = plt.subplots(1, panels, figsize=(5.2 * panels, 4.2), squeeze=False)
    n_cases = int(np.sum(np.isfinite(s["probes/max_crest"][:, 0]))) if n_probes else 0
    for p in range(n_probes):
        ax = axes[0, p]
        x, q = exceedance(s["probes/crests"][p])
        ax.semilogy(x, q, ".", ms=3, color="C0", label=f"crests ({x.size} in {n_cases} cases)")
        k, scale = s["probes/weibull"][p]
        if np.isfinite(k) and x.size:
            xx = np.linspace(0, x.max() * 1.2, 200)
            ax.semilogy(xx, np.exp(-(xx / scale) ** k), "-", color="C0", lw=1,
                        label=f"Weibull k = {k:.2f}, s = {scale:.3g} m")
        xm, qm = exceedance(s["probes/max_crest"][:, p])
        ax.semilogy(xm, qm, "s", ms=4, color="C3", label="largest crest per case")
        c, loc, sc = s["probes/max_crest_gev"][p]
        if np.isfinite(c) and xm.size:
            xx = np.linspace(xm.min() * 0.8, xm.max() * 1.2, 200)
            ax.semilogy(xx, st.genextreme.sf(xx, c, loc, sc), "--", color="C3", lw=1,
                        label="GEV fit")
        ax.set_xlabel(f"crest at x = {res.probe_x[p]:g} m (m)")
        ax.set_ylabel("exceedance probability")
        ax.set_ylim(bottom=max(1e-4, 0.5 / max(x.size, 1)))
        ax.legend(fontsize=7)
    if n_sensors:
        ax = axes[0, -1]
        for j in range(n_sensors):
            xm, qm = exceedance(s["sensors/peak"][:, j])
            ax.semilogy(xm, qm, "o", ms=4, color=f"C{j}", label=f"sensor {j} peaks")
            c, loc, sc = s["sensors/peak_gev"][j]
            if np.isfinite(c) and xm.size:
                xx = np.linspace(xm.min() * 0.8, xm.max() * 1.2, 200)
                ax.semilogy(xx, st.genextreme.sf(xx, c, loc, sc), "--", color=f"C{j}", lw=1)
        ax.set_xlabel("peak pressure (Pa)")
        ax.set_ylabel("exceedance probability")
        ax.legend(fontsize=7)
    return _finish(fig, f"{res.attrs.get('name', '')}: ensemble of {len(res.labels)} cases, "
                   f"statistics after t = {s['t_start']:.3g} s",
                   Path(out) if out else run_dir / "exceedance.png")


def plot_calibration(out_dir: str | Path) -> list[Path]:
    """Plot ``out_dir/calibration.h5``: ``loss.png`` (misfit and parameters against the
    iteration) and ``probe.png`` (the record with the probe series before and after)."""
    from jaxslosh.output.results import load_calibration

    cal = load_calibration(out_dir)
    out_dir = cal["path"].parent
    hist, attrs = cal["history"], cal["attrs"]
    names = str(attrs["params"]).split(",")
    it = np.arange(len(hist["loss"]))
    fig, axes = plt.subplots(1 + len(names), 1, figsize=(7, 2.6 * (1 + len(names))),
                             sharex=True, squeeze=False)
    ax = axes[0, 0]
    ax.semilogy(it, hist["rms"], "o-")
    best = int(attrs["best_iteration"])
    ax.semilogy([best], [hist["rms"][best]], "r*", ms=12, label=f"lowest (iteration {best})")
    window = np.asarray(attrs["window"])
    ax.set_ylabel(f"RMS misfit, {window[0]:g}-{window[1]:g} s (m)")
    ax.legend(fontsize=8)
    ax.set_title(f"calibration of {', '.join(names)} ({attrs.get('optimizer', '')}, "
                 f"lr {attrs.get('learning_rate', '')} on log p)", fontsize=10)
    for k, n in enumerate(names):
        axes[k + 1, 0].plot(it, hist[n], "o-")
        axes[k + 1, 0].set_ylabel(n)
    axes[-1, 0].set_xlabel("iteration")
    fig.tight_layout()
    loss_png = out_dir / "loss.png"
    fig.savefig(loss_png, dpi=110)
    plt.close(fig)
    pngs = [loss_png]
    if "after" in cal:
        fig, ax = plt.subplots(figsize=(10, 4))
        ax.axvspan(window[0], window[1], color="0.92", label="fitting window")
        for label, style in (("before", "C0--"), ("after", "C3-")):
            g = cal[label]
            m = g["attrs"]
            ax.plot(g["time"], g["elevation"], style, lw=1.2,
                    label=f"{label}: fit RMS {m['fit_rms'] * 1e3:.1f} mm, "
                          f"r {m['fit_correlation']:.3f}; "
                          f"held-out RMS {m['holdout_rms'] * 1e3:.1f} mm, "
                          f"r {m['holdout_correlation']:.3f}")
        ax.plot(cal["record"]["time"], cal["record"]["elevation"], "k.", ms=3,
                label=f"record {Path(str(attrs.get('record_file', ''))).name}")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("elevation (m)")
        ax.legend(loc="upper left", fontsize=8)
        cal_txt = ", ".join(f"{n} {attrs[f'start_{n}']:.4g} -> {attrs[f'calibrated_{n}']:.4g}"
                            for n in names)
        ax.set_title(f"probe before and after calibration: {cal_txt}", fontsize=10)
        fig.tight_layout()
        probe_png = out_dir / "probe.png"
        fig.savefig(probe_png, dpi=110)
        plt.close(fig)
        pngs.append(probe_png)
    return pngs

