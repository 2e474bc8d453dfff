"""Statistics of an ensemble sweep: crest and sensor-peak exceedance across random seas.

Per case c and probe p, the elevation record after ``t_start`` (the ramp) is cut into
zero-up-crossing waves (up-crossings of the still level eta = 0); each wave's **crest** is its
largest elevation (m). Per case also the **largest crest** at each probe and the **peak** of
each sensor (Pa: the every-step peak where the sweep kept it, else the sampled maximum).

Across cases:

- the pooled crests of every case at a probe, their empirical exceedance probability
  Q(eta_c > x) = rank / (n + 1), and a fitted two-parameter **Weibull** law
  Q(x) = exp(-(x / s)^k) (scipy.stats.weibull_min, location 0), the usual model of crest
  heights (Rayleigh is k = 2 for a narrow-band linear sea);
- the per-case largest crests and sensor peaks, their exceedance, and a fitted **GEV** law
  (scipy.stats.genextreme: shape, location, scale) for the maximum over a run of that
  length, fitted where at least 5 cases completed.

:func:`ensemble_statistics` computes them from a sweep's results.h5 and writes the group
``statistics/`` into it (layout in :mod:`jaxslosh.output.results`); ``jaxslosh sweep`` does
so for every sweep over a seed, ``jaxslosh stats DIR`` for any sweep.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["crests", "exceedance", "EnsembleStatistics", "ensemble_statistics",
           "is_ensemble", "default_start"]

MIN_CASES_FOR_GEV = 5


def crests(time: np.ndarray, elevation: np.ndarray, t_start: float = 0.0) -> np.ndarray:
    """Crest heights (m) of the zero-up-crossing waves of ``elevation`` (T,) after
    ``t_start`` (s); a wave is complete between two up-crossings of 0 (NaN samples end it)."""
    keep = (time >= t_start) & np.isfinite(elevation)
    eta = elevation[keep]
    if eta.size < 3:
        return np.zeros(0)
    up = np.nonzero((eta[:-1] < 0.0) & (eta[1:] >= 0.0))[0] + 1
    return np.array([eta[a:b].max() for a, b in zip(up[:-1], up[1:], strict=True)])


def exceedance(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sorted values ascending, empirical exceedance probability rank / (n + 1))."""
    x = np.sort(np.asarray(values, float)[np.isfinite(values)])
    n = x.size
    return x, 1.0 - np.arange(1, n + 1) / (n + 1)


@dataclass(frozen=True)
class EnsembleStatistics:
    """The statistics of one ensemble (module docstring). Probe arrays have P, sensor arrays
    S entries; ``crests`` is a list (P) of pooled crest arrays (m)."""

    t_start: float
    crests: list
    crest_case: list              # the case index of each pooled crest
    max_crest: np.ndarray         # (C, P) m
    sensor_peak: np.ndarray       # (C, S) Pa
    weibull: np.ndarray           # (P, 2) shape k, scale s (m) of the pooled crests
    max_crest_gev: np.ndarray     # (P, 3) shape, location (m), scale (m); NaN if too few
    sensor_peak_gev: np.ndarray   # (S, 3) shape, location (Pa), scale (Pa)


def is_ensemble(scene) -> bool:
    """A sweep over the seed of an irregular motion."""
    return scene.sweep is not None and any(k.endswith(".seed") for k in scene.sweep.keys)


def default_start(scene) -> float:
    """The end of the longest ramp of the scene's motions (s): statistics start there."""
    from jaxslosh.motion import make_motion

    motion = make_motion(scene, keep_zero=True)
    return max(motion.jump_times, default=0.0)


def _weibull(x: np.ndarray) -> np.ndarray:
    from scipy import stats

    x = x[x > 0]
    if x.size < 3:
        return np.full(2, np.nan)
    k, _, s = stats.weibull_min.fit(x, floc=0.0)
    return np.array([k, s])


def _gev(x: np.ndarray) -> np.ndarray:
    from scipy import stats

    x = x[np.isfinite(x)]
    if x.size < MIN_CASES_FOR_GEV or np.ptp(x) == 0:
        return np.full(3, np.nan)
    return np.asarray(stats.genextreme.fit(x), float)


def ensemble_statistics(run_dir: str | Path, t_start: float | None = None,
                        write: bool = True) -> EnsembleStatistics:
    """The statistics of the sweep in ``run_dir`` (cases that did not complete are left out;
    ``t_start`` defaults to the end of the motions' ramps); written to its results.h5 as
    ``statistics/`` unless ``write`` is False."""
    from jaxslosh.output.results import load_results, write_statistics
    from jaxslosh.scene import scene_from_toml

    res = load_results(run_dir)
    if not hasattr(res, "cases"):
        raise ValueError(f"{run_dir}: statistics need a sweep's results.h5 (this is a run)")
    scene = scene_from_toml(res.attrs["config_toml"], source=res.attrs.get("scene_source")
                            or None)
    if t_start is None:
        t_start = default_start(scene)
    done = np.array([str(s) == "completed" for s in res.cases["status"]])
    n_cases, _, n_probes = res.elevation.shape
    pooled, owner = [], []
    max_crest = np.full((n_cases, n_probes), np.nan)
    for p in range(n_probes):
        per_case = [crests(res.time, res.elevation[c, :, p], t_start) if done[c] else
                    np.zeros(0) for c in range(n_cases)]
        for c, cr in enumerate(per_case):
            if cr.size:
                max_crest[c, p] = cr.max()
        pooled.append(np.concatenate(per_case))
        owner.append(np.concatenate([np.full(cr.size, c) for c, cr in enumerate(per_case)]))
    series = res.peak_pressure if res.peak_pressure is not None else res.pressure
    after = res.time >= t_start
    sensor_peak = np.full((n_cases, series.shape[2]), np.nan)
    if series.shape[2]:
        sensor_peak[done] = np.nanmax(series[done][:, after], axis=1)
    stats = EnsembleStatistics(
        t_start=float(t_start), crests=pooled, crest_case=owner, max_crest=max_crest,
        sensor_peak=sensor_peak,
        weibull=np.array([_weibull(x) for x in pooled]).reshape(n_probes, 2),
        max_crest_gev=np.array([_gev(max_crest[:, p]) for p in range(n_probes)]
                               ).reshape(n_probes, 3),
        sensor_peak_gev=np.array([_gev(sensor_peak[:, s]) for s in range(series.shape[2])]
                                 ).reshape(series.shape[2], 3))
    if write:
        write_statistics(res.path, stats)
    return stats
