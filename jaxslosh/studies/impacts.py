"""Impact metrics of a wall-pressure series: what a sloshing-impact comparison reports.

A measured impact record (SPHERIC Test 10: 1 kHz, each sample the mean and the max of a 1 ms
block) and a simulation's every-step sensor series are compared like for like by first reducing
both to the same blocks (:func:`block_series`). Then, for each impact (:func:`impact_metrics`):

- arrival time t_a (s): the time of the block max at the impact's peak;
- peak (Pa): that block max;
- rise/fall above half the peak: the contiguous interval around the peak where the series
  stays above peak / 2, its duration (s) and the pressure impulse I = int p dt over it (Pa s,
  trapezoidal rule on the series given);
- plateau (Pa): the mean pressure from t_a + 0.1 s to t_a + 0.2 s (the post-impact
  hydrostatic-like load; PHYSICS_NOTES s.4 gives 4-6.5 mbar for the stored run).

Impacts are the local maxima above ``threshold`` (Pa) that are the largest within
``separation`` (s) on either side. For the whole record: the slow pre-impact swing (the
largest pressure before the first impact's rise, :func:`pre_impact_swing`) and, against a
reference series, the RMS of the difference of the block means (:func:`series_rms`).

A run with ``run.output_interval = 0.001`` writes these blocks itself: ``sensors/peak_pressure``
and ``sensors/mean_pressure`` are the every-step maximum and mean of each interval.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jaxslosh.output.records import compare

__all__ = ["Impact", "block_series", "find_impacts", "impact_metrics", "pre_impact_swing",
           "series_rms", "run_blocks", "run_impacts", "ImpactComparison",
           "compare_with_record", "pressure_record_of", "sensor_run"]


@dataclass(frozen=True)
class Impact:
    """One impact (SI units: s, Pa, Pa s)."""

    arrival: float
    peak: float
    duration_above_half: float
    impulse: float
    plateau: float


def block_series(t, p, block: float = 1e-3):
    """(block centre times, block means, block maxima) of a series ``p(t)`` over consecutive
    blocks of ``block`` seconds starting at t[0] (the experiment's 1 ms sampling). A block
    without samples is dropped."""
    t, p = np.asarray(t, float), np.asarray(p, float)
    if t.ndim != 1 or t.shape != p.shape:
        raise ValueError(f"block_series: t and p must be equal 1D arrays, got {t.shape} and "
                         f"{p.shape}")
    k = np.floor((t - t[0]) / block + 1e-9).astype(int)
    ids, start = np.unique(k, return_index=True)
    mean = np.add.reduceat(p, start) / np.diff(np.append(start, len(p)))
    peak = np.maximum.reduceat(p, start)
    return t[0] + (ids + 0.5) * block, mean, peak


def find_impacts(t, p, threshold: float, separation: float = 0.5, min_plateau: float = 0.0,
                 plateau_window: tuple[float, float] = (0.1, 0.2)) -> np.ndarray:
    """Indices of the impacts: samples above ``threshold`` (Pa) that wet the wall and are the
    largest such within ``separation`` (s) before and after them (first of equal maxima).

    Wetting the wall (with ``min_plateau`` > 0, Pa): the pressure stays at least
    ``min_plateau`` for at least half of the WET_AFTER seconds after the peak (their median),
    and its mean over ``plateau_window`` (s) after it is at least ``min_plateau`` too. A
    droplet's spike on a dry wall, or a spray of them, is then not an impact and does not
    hide the wave's impact that follows, whether that comes later than the plateau window (a
    droplet 0.3 s ahead) or inside it (droplets 0.13-0.15 s ahead, as in the SPH run of
    SPHERIC Test 10 at dx = 0.006: three spikes within 30 ms, then the wall dry for 60 ms)."""
    t, p = np.asarray(t, float), np.asarray(p, float)
    candidates = np.flatnonzero(p > threshold)
    if min_plateau > 0:
        # Two comparisons, not min() of the two: min(x, nan) is x, and a peak too near the
        # end of the series for a plateau (nan) must not count as wetting the wall.
        wets = [_wet_median(t, p, i) >= min_plateau
                and _plateau(t, p, i, plateau_window) >= min_plateau for i in candidates]
        candidates = candidates[np.asarray(wets, bool)]
    eligible = np.full(p.shape, -np.inf)
    eligible[candidates] = p[candidates]
    out: list[int] = []
    for i in candidates:
        a, b = np.searchsorted(t, [t[i] - separation, t[i] + separation], side="left")
        if p[i] >= eligible[a:b + 1].max() and (not out or t[i] - t[out[-1]] > separation):
            out.append(int(i))
    return np.asarray(out, int)


# The wall stays wet after an impact for at least this long (s): find_impacts.
WET_AFTER = 0.1


def _wet_median(t, p, i) -> float:
    """The median of p over the WET_AFTER seconds after sample i (the peak left out)."""
    after = (t > t[i]) & (t <= t[i] + WET_AFTER)
    return float(np.median(p[after])) if after.any() else float("nan")


def _plateau(t, p, i, window) -> float:
    after = (t >= t[i] + window[0]) & (t <= t[i] + window[1])
    return float(p[after].mean()) if after.any() else float("nan")


def _half_interval(p, i) -> tuple[int, int]:
    half = 0.5 * p[i]
    lo = i
    while lo > 0 and p[lo - 1] > half:
        lo -= 1
    hi = i
    while hi < len(p) - 1 and p[hi + 1] > half:
        hi += 1
    return lo, hi


def impact_metrics(t, p, threshold: float, separation: float = 0.5,
                   plateau_window: tuple[float, float] = (0.1, 0.2),
                   min_plateau: float = 0.0) -> list[Impact]:
    """The :class:`Impact` of every impact of ``p(t)`` (module docstring, :func:`find_impacts`);
    ``t`` s, ``p`` Pa (a block-max series for peaks like the experiment's)."""
    t, p = np.asarray(t, float), np.asarray(p, float)
    impacts = []
    for i in find_impacts(t, p, threshold, separation, min_plateau, plateau_window):
        lo, hi = _half_interval(p, i)
        seg = slice(lo, hi + 1)
        ps, ts = p[seg], t[seg]
        impulse = float(np.sum(0.5 * (ps[1:] + ps[:-1]) * np.diff(ts)))   # trapezoidal
        plateau = _plateau(t, p, i, plateau_window)
        impacts.append(Impact(arrival=float(t[i]), peak=float(p[i]),
                              duration_above_half=float(t[hi] - t[lo]), impulse=impulse,
                              plateau=plateau))
    return impacts


def pre_impact_swing(t, p, threshold: float, separation: float = 0.5,
                     min_plateau: float = 0.0) -> float:
    """The largest pressure (Pa) before the first impact's rise (:func:`find_impacts`), which
    starts at the lowest pressure of the ``separation`` seconds before the impact (the whole
    series' maximum if it has no impact)."""
    t, p = np.asarray(t, float), np.asarray(p, float)
    first = find_impacts(t, p, threshold, separation, min_plateau)
    if len(first) == 0:
        return float(p.max())
    i = int(first[0])
    a = int(np.searchsorted(t, t[i] - separation))
    foot = a + int(np.argmin(p[a:i + 1]))
    return float(p[:foot + 1].max())


def series_rms(t, p, t_ref, p_ref, window: tuple[float, float] | None = None) -> float:
    """RMS (Pa) of p - p_ref at the reference times (``p`` interpolated linearly), over
    ``window`` (s) if given: :func:`jaxslosh.output.records.compare`'s RMS."""
    t0, t1 = (-np.inf, None) if window is None else window
    out = compare(np.asarray(t, float), np.asarray(p, float), np.asarray(t_ref, float),
                  np.asarray(p_ref, float), t_start=t0, t_end=t1)
    if out["points"] < 2:
        raise ValueError("series_rms: the reference has fewer than two samples inside the "
                         "series' span")
    return out["rms"]


def sensor_run(run):
    """``run`` (a run directory, or its loaded Results) as Results; a ValueError for a sweep
    or a run without pressure sensors."""
    from jaxslosh.output.results import Results, SweepResults, load_results

    res = run if isinstance(run, Results) else load_results(run)
    if isinstance(res, SweepResults):
        raise ValueError(f"{run}: a sweep; give one case's run directory")
    if res.pressure.shape[1] == 0:
        raise ValueError(f"{res.path.parent}: the run has no pressure sensors")
    return res


def pressure_record_of(res):
    """The [pressure_record] table (jaxslosh.scene.PressureRecord) of the scene a run's
    Results were made from, None where it has none."""
    from jaxslosh.scene import scene_from_toml

    source = res.attrs.get("scene_source") or None
    return scene_from_toml(res.attrs["config_toml"], source).pressure_record


def run_blocks(res, sensor: int = 0):
    """(t, block max, block mean) in s and Pa of sensor ``sensor`` of a run's
    :class:`~jaxslosh.output.results.Results`: the every-step maximum and mean of each output
    interval where the run kept them (sensors/peak_pressure, sensors/mean_pressure), else the
    readings at the output times for both."""
    if not 0 <= sensor < res.pressure.shape[1]:
        raise ValueError(f"sensor {sensor}: the run has sensors 0 to {res.pressure.shape[1] - 1}")
    peak = res.peak_pressure if res.peak_pressure is not None else res.pressure
    mean = res.mean_pressure if res.mean_pressure is not None else res.pressure
    return res.sensor_time, peak[:, sensor], mean[:, sensor]


def run_impacts(run, threshold: float, separation: float = 0.5, sensor: int = 0,
                min_plateau: float = 0.0) -> tuple[list[Impact], float]:
    """(impacts, pre-impact swing in Pa) of sensor ``sensor`` of a run (its directory, or its
    loaded Results): impacts from the block maxima and the swing from the block means
    (:func:`run_blocks`). ``jaxslosh impacts DIR --threshold PA``."""
    t, peak, mean = run_blocks(sensor_run(run), sensor)
    return (impact_metrics(t, peak, threshold, separation, min_plateau=min_plateau),
            pre_impact_swing(t, mean, threshold, separation, min_plateau))


@dataclass(frozen=True)
class ImpactComparison:
    """A run's impacts against its scene's [pressure_record] (SI units). ``rows``: one dict
    per measured impact k: measured arrival / peak / plateau, the band (mean, sd; NaN where
    the record gives none), the nearest simulated impact within ``separation`` (NaN where
    none): its arrival, peak, plateau, arrival error, whether the peak is inside mean +- sd,
    plateau error (relative). ``swing``: (simulated, measured) pre-impact swing (Pa);
    ``block_mean_rms``: RMS (Pa) of the block-mean difference over the run's span (NaN
    without a mean column); ``record``: the PressureSeries; ``sensor``: the run's sensor
    index it belongs to."""

    rows: list[dict]
    swing: tuple[float, float]
    block_mean_rms: float
    record: object
    simulated: list[Impact]
    sensor: int


def compare_with_record(run) -> ImpactComparison:
    """The run's (its directory, or its loaded Results) sensor of its scene's
    [pressure_record] against that record: the measured
    and the simulated series are reduced alike (the run's output interval should equal the
    record's block, e.g. 1 ms; :class:`jaxslosh.scene.PressureRecord`). Used by
    ``jaxslosh impacts DIR`` and the impact panel of ``jaxslosh plot DIR``."""
    from jaxslosh.output.records import load_pressure_record, resolve_record

    res = sensor_run(run)
    pr = pressure_record_of(res)
    if pr is None:
        raise ValueError(f"{res.path.parent}: the run's scene has no [pressure_record] table")
    rec = load_pressure_record(resolve_record(pr.file, res.attrs.get("scene_source") or None),
                               pr.columns, pr.unit)
    t, peak, mean = run_blocks(res, pr.sensor)
    span = (rec.time >= t[0]) & (rec.time <= t[-1])
    measured = impact_metrics(rec.time[span], rec.block_max[span], pr.threshold,
                              pr.separation, min_plateau=pr.min_plateau)
    simulated = impact_metrics(t, peak, pr.threshold, pr.separation,
                               min_plateau=pr.min_plateau)
    rows = []
    for k, m in enumerate(measured):
        near = [s for s in simulated if abs(s.arrival - m.arrival) <= pr.separation]
        s = min(near, key=lambda s: abs(s.arrival - m.arrival)) if near else None
        band = ((pr.band_mean[k], pr.band_sd[k]) if k < len(pr.band_mean)
                else (np.nan, np.nan))
        nan = float("nan")
        rows.append(dict(
            impact=k + 1, measured_arrival_s=m.arrival, measured_peak_pa=m.peak,
            measured_plateau_pa=m.plateau, band_mean_pa=band[0], band_sd_pa=band[1],
            arrival_s=s.arrival if s else nan, peak_pa=s.peak if s else nan,
            plateau_pa=s.plateau if s else nan,
            arrival_error_s=s.arrival - m.arrival if s else nan,
            peak_in_band=bool(s and abs(s.peak - band[0]) <= band[1]),
            plateau_error=(s.plateau / m.plateau - 1.0) if s and m.plateau else nan))
    rec_mean = rec.block_mean if rec.block_mean is not None else rec.block_max
    swing = (pre_impact_swing(t, mean, pr.threshold, pr.separation, pr.min_plateau),
             pre_impact_swing(rec.time[span], rec_mean[span], pr.threshold, pr.separation,
                              pr.min_plateau))
    rms = (series_rms(t, mean, rec.time, rec.block_mean, (t[0], t[-1]))
           if rec.block_mean is not None and span.sum() >= 2 else float("nan"))
    return ImpactComparison(rows=rows, swing=swing, block_mean_rms=rms, record=rec,
                            simulated=simulated, sensor=pr.sensor)
