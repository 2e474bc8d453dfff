"""results.h5: written incrementally (flushed after every chunk) and read back.

Layout (SI units; T output times, P probes, S sensors, Nf fluid and Nw wall particles):

    /                       attrs: config_toml (resolved scene), jaxslosh_version, model,
                                   status ("running" | "completed" | "failed: ..."), and the
                                   derived numbers dt, h, sound_speed, omega1, n_fluid, n_wall
    probes/time       (T,)     s
    probes/x          (P,)     m from the left wall
    probes/elevation  (T, P)   m, relative to the still level, along the tank vertical
    sensors/time      (T,)     s
    sensors/position  (S, 2)   m, tank frame
    sensors/pressure  (T, S)   Pa (gauge)
    walls/position    (Nw, 2)  m, tank frame
    health/time       (T,)     s
    health/max_density_error (T,)  max |rho / rho0 - 1|
    health/max_speed  (T,)     m/s, tank frame
    health/particles_outside (T,)  fluid particles outside the tank walls
    health/rebuilds   (T,)     neighbour-list rebuilds in the interval ending at that time
                               (SPH only: the modal models write no health group)
    snapshots/<k>/    position (Nf, 2) m, velocity (Nf, 2) m/s, density (Nf,) kg/m^3,
                      pressure (Nf,) Pa; attrs time (s), step
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

__all__ = ["ResultsWriter", "Results", "load_results"]

_SERIES = {
    "probes": ("elevation",),
    "sensors": ("pressure",),
    "health": ("max_density_error", "max_speed", "particles_outside", "rebuilds"),
}


class ResultsWriter:
    """Appends output rows to results.h5 and flushes after each chunk, so a crash or a kill
    keeps everything written before it."""

    def __init__(self, path: Path, attrs: dict[str, Any], probe_x, sensor_positions,
                 wall_positions, groups: tuple[str, ...] = ("probes", "sensors", "health")):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.file = h5py.File(self.path, "w")
        f = self.file
        for k, v in attrs.items():
            f.attrs[k] = v
        f.attrs["status"] = "running"
        p = len(probe_x)
        s = len(sensor_positions)
        f.create_dataset("probes/x", data=np.asarray(probe_x, float).reshape(p))
        f.create_dataset("sensors/position", data=np.asarray(sensor_positions, float).reshape(s, 2))
        f.create_dataset("walls/position", data=np.asarray(wall_positions, float))
        self.groups = groups
        for group in groups:
            f.create_dataset(f"{group}/time", shape=(0,), maxshape=(None,), dtype="f8")
        f.create_dataset("probes/elevation", shape=(0, p), maxshape=(None, p), dtype="f8")
        f.create_dataset("sensors/pressure", shape=(0, s), maxshape=(None, s), dtype="f8")
        if "health" in groups:
            for name in _SERIES["health"]:
                f.create_dataset(f"health/{name}", shape=(0,), maxshape=(None,), dtype="f8")
        f.create_group("snapshots")
        f.flush()
        self.n_snapshots = 0

    def append(self, time, series: dict[str, np.ndarray]) -> None:
        """Append rows: ``series`` maps "group/name" to arrays with a leading time axis."""
        time = np.asarray(time, float)
        n = len(time)
        for group in self.groups:
            _extend(self.file[f"{group}/time"], time)
        for key, rows in series.items():
            ds = self.file[key]
            rows = np.asarray(rows, float).reshape((n,) + ds.shape[1:])
            _extend(ds, rows)
        self.file.flush()

    def snapshot(self, time: float, step: int, **fields: np.ndarray) -> None:
        g = self.file.create_group(f"snapshots/{self.n_snapshots:05d}")
        g.attrs["time"] = float(time)
        g.attrs["step"] = int(step)
        for k, v in fields.items():
            g.create_dataset(k, data=np.asarray(v))
        self.n_snapshots += 1
        self.file.flush()

    def set_attrs(self, **attrs) -> None:
        for k, v in attrs.items():
            self.file.attrs[k] = v
        self.file.flush()

    def close(self, status: str) -> None:
        if self.file.id.valid:
            self.file.attrs["status"] = status
            self.file.flush()
            self.file.close()


def _extend(ds, rows):
    n0 = ds.shape[0]
    ds.resize(n0 + rows.shape[0], axis=0)
    ds[n0:] = rows


@dataclass(frozen=True)
class Results:
    """A results.h5 read into numpy arrays (see the module docstring for units)."""

    path: Path
    attrs: dict[str, Any]
    probe_time: np.ndarray
    probe_x: np.ndarray
    elevation: np.ndarray
    sensor_time: np.ndarray
    sensor_position: np.ndarray
    pressure: np.ndarray
    wall_position: np.ndarray
    health: dict[str, np.ndarray]
    snapshot_times: np.ndarray

    @property
    def status(self) -> str:
        return str(self.attrs.get("status", ""))

    def snapshot(self, k: int) -> dict[str, np.ndarray]:
        """Snapshot ``k`` (negative counts from the end) as a dict of arrays plus ``time``."""
        with h5py.File(self.path, "r", locking=False) as f:
            names = sorted(f["snapshots"])
            g = f["snapshots"][names[k]]
            out = {name: g[name][()] for name in g}
            out["time"] = float(g.attrs["time"])
        return out


def load_results(path: str | Path) -> Results:
    """Read ``DIR/results.h5`` (or the file itself) into a :class:`Results`."""
    path = Path(path)
    if path.is_dir():
        path = path / "results.h5"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no results file")
    # No file lock: a run in progress can be read (it flushes after every chunk).
    with h5py.File(path, "r", locking=False) as f:
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        health = {k: f["health"][k][()] for k in f["health"]} if "health" in f else {}
        snaps = sorted(f["snapshots"])
        snap_t = np.array([f["snapshots"][s].attrs["time"] for s in snaps])
        return Results(
            path=path, attrs=attrs,
            probe_time=f["probes/time"][()], probe_x=f["probes/x"][()],
            elevation=f["probes/elevation"][()],
            sensor_time=f["sensors/time"][()], sensor_position=f["sensors/position"][()],
            pressure=f["sensors/pressure"][()], wall_position=f["walls/position"][()],
            health=health, snapshot_times=snap_t)
