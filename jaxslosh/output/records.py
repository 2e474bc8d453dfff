"""Measured records to compare runs with: probe elevation (CSV of time and elevation) and the
error metrics against it; wall pressure (a table of block maxima and means of one sensor)."""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from jaxslosh.errors import JaxsloshError

__all__ = ["RecordError", "numeric_rows", "load_record", "resolve_record", "check_record",
           "compare", "PressureSeries", "load_pressure_record"]


class RecordError(JaxsloshError, ValueError):
    """A record file that is missing or malformed; the message names the file and the problem."""


def resolve_record(name: str, scene_source: str | None = None) -> Path:
    """Find a record: an existing path; else beside the scene file; else in the package data."""
    candidates = [Path(name)]
    if scene_source:
        candidates.append(Path(scene_source).parent / name)
    candidates.append(Path(str(resources.files("jaxslosh") / "data" / Path(name).name)))
    for c in candidates:
        if c.is_file():
            return c
    raise RecordError(f"record.file: {name!r} not found (looked in "
                      f"{', '.join(str(c) for c in candidates)})")


def numeric_rows(path: str | Path, n_columns: int | None = None, error: type = RecordError,
                 min_rows: int = 2, what: str = "record") -> tuple[np.ndarray, list[int]]:
    """The numeric rows (R, C) of a delimited text file (commas, semicolons or whitespace) and
    their line numbers. Blank lines, ``#`` and ``//`` comments and the header lines before the
    first numeric row are skipped; every row must have ``n_columns`` (default: the first
    row's) finite numbers. A problem raises ``error`` naming the file and the line."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: {what} file not found")
    rows, lines = [], []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        s = line.strip()
        if not s or s.startswith("#") or s.startswith("//"):
            continue
        sep = "," if "," in s else ";" if ";" in s else None
        parts = [p.strip() for p in s.split(sep)] if sep else s.split()
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            if not rows:   # a header line
                continue
            raise error(f"{path}:{lineno}: not a row of numbers: {s!r}") from None
        expected = n_columns if n_columns is not None else (len(rows[0]) if rows else None)
        if expected is not None and len(vals) != expected:
            raise error(f"{path}:{lineno}: {len(vals)} columns, expected {expected}: {s!r}")
        if not all(np.isfinite(vals)):
            raise error(f"{path}:{lineno}: not finite: {s!r}")
        rows.append(vals)
        lines.append(lineno)
    if len(rows) < min_rows:
        raise error(f"{path}: needs at least {min_rows} data rows (got {len(rows)})")
    return np.asarray(rows, float), lines


def load_record(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(t (s), elevation (m)) from a CSV with two numeric columns (:func:`numeric_rows`).
    Times are sorted and duplicated times averaged (digitized records have both)."""
    data, _ = numeric_rows(path, 2, RecordError, 2, "record")
    t, inverse = np.unique(data[:, 0], return_inverse=True)
    eta = np.bincount(inverse, weights=data[:, 1]) / np.bincount(inverse)
    return t, eta


@dataclass(frozen=True)
class PressureSeries:
    """A measured wall-pressure record in SI units: ``time`` (T,) s, ``block_max`` (T,) Pa,
    ``block_mean`` (T,) Pa or None where the record has no mean column; ``path`` its file."""

    path: Path
    time: np.ndarray
    block_max: np.ndarray
    block_mean: np.ndarray | None


def load_pressure_record(path: str | Path, columns: tuple[str, ...], unit: str = "Pa"
                         ) -> PressureSeries:
    """The record of a ``[pressure_record]`` table (jaxslosh.scene.PressureRecord): a table
    with one column per name in ``columns`` ("t", "max", "mean", "" to ignore), pressures in
    ``unit`` (Pa, kPa, mbar or bar) converted to Pa. Times must increase."""
    from jaxslosh.scene import PRESSURE_UNITS

    data, lines = numeric_rows(path, len(columns), RecordError, 2, "pressure record")
    t = data[:, columns.index("t")]
    bad = np.nonzero(np.diff(t) <= 0)[0]
    if bad.size:
        raise RecordError(f"{path}:{lines[bad[0] + 1]}: times must increase "
                          f"({t[bad[0]]:g} then {t[bad[0] + 1]:g} s)")
    scale = PRESSURE_UNITS[unit]
    mean = data[:, columns.index("mean")] * scale if "mean" in columns else None
    return PressureSeries(Path(path), t, data[:, columns.index("max")] * scale, mean)


def check_record(scene) -> None:
    """Find and parse the scene's [record] and [pressure_record] files, where it has them,
    before any compute; a missing or malformed file raises :class:`RecordError` naming
    record.file or pressure_record.file."""
    for key, load in (("record", lambda r: load_record(resolve_record(r.file, scene.source))),
                      ("pressure_record", lambda r: load_pressure_record(
                          resolve_record(r.file, scene.source), r.columns, r.unit))):
        table = getattr(scene, key)
        if table is None:
            continue
        try:
            load(table)
        except RecordError as exc:
            msg = str(exc).removeprefix("record.file: ")
            raise RecordError(f"{key}.file: {msg}") from None


def compare(t_model, eta_model, t_record, eta_record, t_start: float = 0.0,
            t_end: float | None = None) -> dict[str, float]:
    """RMS error (m) and Pearson correlation of a model series interpolated at the record's
    times, over the record points in [t_start, t_end] that the model covers."""
    t_end = np.inf if t_end is None else t_end
    m = (t_record >= t_start) & (t_record <= t_end) & (t_record >= t_model[0]) & \
        (t_record <= t_model[-1])
    if m.sum() < 2:
        return dict(rms=float("nan"), correlation=float("nan"), points=int(m.sum()))
    model = np.interp(t_record[m], t_model, eta_model)
    err = model - eta_record[m]
    return dict(rms=float(np.sqrt(np.mean(err**2))),
                correlation=float(np.corrcoef(model, eta_record[m])[0, 1]),
                points=int(m.sum()), t_start=float(t_record[m][0]), t_end=float(t_record[m][-1]))
