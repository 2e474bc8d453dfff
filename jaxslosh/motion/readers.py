"""Readers of tank-motion records: plain tables, DualSPHysics motion files and OpenFOAM
``tabulated6DoFMotion`` tables, into one host-side :class:`MotionRecord` in SI units.

Conventions of the 2D projection (tank x along the inertial x, z up; jaxslosh's theta is
counter-clockwise positive seen with y into the page, so the right wall (+x) rises):

- **table** (CSV, semicolon or whitespace separated; ``#`` and ``//`` comments and leading
  header lines skipped): the scene's ``motion.columns`` name each column in file order, one
  of ``t x z theta x_rate z_rate theta_rate x_acceleration z_acceleration
  theta_acceleration`` or ``""`` to skip it; angles in ``motion.angle_unit``.
- **dualsphysics**: ``mvrectfile`` ``t;x;y;z`` (m; y is dropped) in ``motion.file``, and/or
  ``mvrotfile`` ``t;angle`` in ``motion.rotation_file`` (degrees unless ``angle_unit``
  says rad), the rotation about an axis along +y, right-handed: a positive angle lowers the
  +x wall, so theta = -angle.
- **openfoam**: ``tabulated6DoFMotion`` ``N ( (t ((x y z) (rx ry rz))) ... )``, translations
  in m and rotations in degrees (OpenFOAM's convention) about x, y, z; surge = x, heave = z,
  theta = -ry (right-handed about +y, as above).

Any problem raises :class:`MotionRecordError`, one line naming the file and the line.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jaxslosh.output.records import numeric_rows
from jaxslosh.scene import SceneError

__all__ = ["MotionRecord", "MotionRecordError", "read_table", "read_dualsphysics",
           "read_openfoam", "DEGREES_OF_FREEDOM"]

DEGREES_OF_FREEDOM = ("x", "z", "theta")


class MotionRecordError(SceneError):
    """A motion record that is missing or malformed: the message names the file and line."""


@dataclass(frozen=True)
class MotionRecord:
    """A motion record on the host: times (K,) s, strictly increasing, and its columns {name:
    (K,)} in SI units (m, m/s, m/s^2, rad, rad/s, rad/s^2), names as in the module
    docstring; ``source`` names the file(s) and ``last_line`` the line of the last sample."""

    time: np.ndarray
    columns: dict
    source: str
    last_line: int

    def degrees_of_freedom(self) -> tuple[str, ...]:
        """The degrees of freedom the record moves (a column of zeros moves nothing)."""
        return tuple(d for d in DEGREES_OF_FREEDOM
                     if d in self.columns and np.any(self.columns[d] != 0.0))


def _rows(path: Path, n_columns: int | None = None) -> tuple[np.ndarray, list[int]]:
    """Numeric rows of a delimited text file and their line numbers."""
    return numeric_rows(path, n_columns, MotionRecordError, 4, "motion record")


def _check_time(path, t: np.ndarray, lines: list[int]) -> None:
    bad = np.nonzero(np.diff(t) <= 0)[0]
    if bad.size:
        k = int(bad[0]) + 1
        raise MotionRecordError(f"{path}:{lines[k]}: time {t[k]:g} s does not increase "
                                f"(previous {t[k - 1]:g} s); times must be strictly "
                                "increasing")


def _angle_factor(angle_unit: str) -> float:
    return math.pi / 180.0 if angle_unit == "deg" else 1.0


def read_table(path: str | Path, columns: tuple[str, ...], angle_unit: str = "deg"
               ) -> MotionRecord:
    """A delimited table whose columns are named by ``columns`` (module docstring)."""
    path = Path(path)
    data, lines = _rows(path, len(columns))
    out = {}
    for j, name in enumerate(columns):
        if name:
            factor = _angle_factor(angle_unit) if name.startswith("theta") else 1.0
            out[name] = data[:, j] * factor
    t = out.pop("t")
    _check_time(path, t, lines)
    return MotionRecord(time=t, columns=out, source=str(path), last_line=lines[-1])


def read_dualsphysics(path: str | Path | None, rotation_path: str | Path | None,
                      angle_unit: str = "deg") -> MotionRecord:
    """DualSPHysics ``mvrectfile`` (t;x;y;z) and/or ``mvrotfile`` (t;angle) (module
    docstring); with both, their times must agree."""
    columns, t, lines, source = {}, None, None, []
    if path:
        path = Path(path)
        data, lines = _rows(path, 4)
        t = data[:, 0]
        _check_time(path, t, lines)
        columns.update(x=data[:, 1], z=data[:, 3])
        source.append(str(path))
    if rotation_path:
        rotation_path = Path(rotation_path)
        data, rot_lines = _rows(rotation_path, 2)
        _check_time(rotation_path, data[:, 0], rot_lines)
        if t is not None and (len(data) != len(t) or np.max(np.abs(data[:, 0] - t)) > 1e-9):
            raise MotionRecordError(f"{rotation_path}: its times differ from those of {path}; "
                                    "give both files on the same times")
        t, lines = data[:, 0], rot_lines
        columns["theta"] = -data[:, 1] * _angle_factor(angle_unit)
        source.append(str(rotation_path))
    if t is None:
        raise MotionRecordError("motion.file: give a DualSPHysics mvrectfile in motion.file "
                                "and/or an mvrotfile in motion.rotation_file")
    return MotionRecord(time=t, columns=columns, source=" + ".join(source),
                        last_line=lines[-1])


_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_ENTRY = re.compile(rf"\(\s*({_NUMBER})\s*\(\s*\(\s*({_NUMBER})\s+({_NUMBER})\s+({_NUMBER})"
                    rf"\s*\)\s*\(\s*({_NUMBER})\s+({_NUMBER})\s+({_NUMBER})\s*\)\s*\)\s*\)")


def read_openfoam(path: str | Path) -> MotionRecord:
    """An OpenFOAM ``tabulated6DoFMotion`` table (module docstring), one entry per line."""
    path = Path(path)
    if not path.is_file():
        raise MotionRecordError(f"{path}: motion record not found")
    rows, lines, count, count_line = [], [], None, 0
    in_block = False
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        s = line.split("//")[0].strip()
        if not s:
            continue
        if not in_block:
            if re.fullmatch(r"\d+", s) and count is None:
                count, count_line = int(s), lineno
                continue
            if s == "(":
                in_block = True
                continue
            if s.startswith("(") and count is not None:   # "N (" on one line is not used
                in_block = True
            else:
                continue
        if s == ")":
            break
        m = _ENTRY.fullmatch(s)
        if m is None:
            raise MotionRecordError(f"{path}:{lineno}: not an entry (t ((x y z) (rx ry rz))): "
                                    f"{s!r}")
        rows.append([float(v) for v in m.groups()])
        lines.append(lineno)
    if len(rows) < 4:
        raise MotionRecordError(f"{path}: needs at least 4 entries (t ((x y z) (rx ry rz))), "
                                f"got {len(rows)}")
    if count is not None and count != len(rows):
        raise MotionRecordError(f"{path}:{count_line}: announces {count} entries, the list "
                                f"has {len(rows)}")
    data = np.asarray(rows)
    _check_time(path, data[:, 0], lines)
    columns = dict(x=data[:, 1], z=data[:, 3], theta=-np.radians(data[:, 5]))
    return MotionRecord(time=data[:, 0], columns=columns, source=str(path),
                        last_line=lines[-1])
