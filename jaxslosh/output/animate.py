"""Animations of the particle snapshots in results.h5: an MP4 where ffmpeg is installed, a
GIF otherwise.

Each frame is one snapshot (so the frame count is the number of snapshots: set
``run.snapshot_interval``, e.g. 0.05 s, when running), in the tank frame: the fluid particles
coloured by pressure (Pa) or speed (m/s) on one colour scale for the whole film, the tank
outline (with its ceiling if it has one), the wall particles in grey, a marker at each
probe's measured elevation, and the time stamp.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import tomllib  # noqa: E402

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402

from jaxslosh.output.results import SweepResults, load_results  # noqa: E402

__all__ = ["animate", "COLORS"]

COLORS = ("pressure", "speed")


def animate(run_dir: str | Path, out: str | Path | None = None, color: str = "pressure",
            fps: float | None = None, case: int | None = None, dpi: int = 80) -> Path:
    """Write an animation of ``run_dir/results.h5`` and return its path: ``out`` (default
    ``run_dir/particles.mp4``, or ``.gif`` without ffmpeg; the suffix of ``out`` picks the
    format). ``color`` is "pressure" or "speed"; ``fps`` defaults to real time (one frame
    per snapshot interval), capped at 30; ``case`` picks a sweep's case."""
    if color not in COLORS:
        raise ValueError(f"color: must be one of {' | '.join(COLORS)} (got {color!r})")
    res = load_results(run_dir)
    run_dir = res.path.parent
    sweep = isinstance(res, SweepResults)
    if sweep and case is None:
        raise ValueError(f"{res.path}: a sweep of {len(res.labels)} cases: give case=K "
                         "(--case K)")
    frames = [res.snapshot(k, case) if sweep else res.snapshot(k)
              for k in range(len(res.snapshot_times))]
    if len(frames) < 2:
        raise ValueError(f"{res.path}: {len(frames)} snapshot(s), an animation needs at "
                         "least 2: run with --set run.snapshot_interval=0.05")
    scene = tomllib.loads(str(res.cases["config_toml"][case]) if sweep
                          else res.attrs["config_toml"])
    length, height = scene["tank"]["length"], scene["tank"]["height"]
    ceiling = scene["tank"].get("ceiling", False)
    values = [_color_values(f, color) for f in frames]
    lo, hi = np.nanpercentile(np.concatenate(values), [1, 99])
    probe_t = res.time if sweep else res.probe_time
    elevation = res.elevation[case] if sweep else res.elevation
    depth = scene["fluid"]["depth"]

    fig, ax = plt.subplots(figsize=(7.5, 7.5 * height / length * 0.9 + 1.0))
    walls = None if sweep else res.wall_position
    if walls is not None and len(walls):
        ax.scatter(walls[:, 0], walls[:, 1], s=2, c="0.75", lw=0)
    outline = ([0, 0, length, length, 0], [height, 0, 0, height, height]) if ceiling else \
        ([0, 0, length, length], [height, 0, 0, height])
    ax.plot(*outline, color="k", lw=1.2)
    dots = ax.scatter(frames[0]["position"][:, 0], frames[0]["position"][:, 1], s=_size(frames),
                      c=values[0], cmap="viridis", vmin=lo, vmax=hi, lw=0)
    fig.colorbar(dots, ax=ax, shrink=0.8,
                 label="pressure (Pa)" if color == "pressure" else "speed (m/s)")
    marks = ax.plot(res.probe_x, np.full(len(res.probe_x), depth), "rv", ms=7,
                    label="probe elevation")[0]
    for x in res.probe_x:
        ax.axvline(x, color="r", lw=0.5, ls=":")
    stamp = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=10)
    ax.set_aspect("equal")
    ax.set_xlim(-0.05 * length, 1.05 * length)
    ax.set_ylim(-0.05 * height, 1.05 * height)
    ax.set_xlabel("x (m), tank frame")
    ax.set_ylabel("z (m)")
    ax.legend(loc="upper right", fontsize=8)
    title = scene.get("name", "")
    if sweep:
        title += f", case {case}: {res.labels[case]}"
    ax.set_title(title, fontsize=10)
    fig.tight_layout()

    def draw(k):
        f = frames[k]
        dots.set_offsets(f["position"])
        dots.set_array(values[k])
        i = int(np.argmin(np.abs(probe_t - f["time"])))
        marks.set_ydata(depth + elevation[i])
        stamp.set_text(f"t = {f['time']:.2f} s")
        return dots, marks, stamp

    dt = np.median(np.diff(res.snapshot_times))
    fps = fps or float(np.clip(1.0 / dt if dt > 0 else 10.0, 1.0, 30.0))
    film = animation.FuncAnimation(fig, draw, frames=len(frames), blit=False)
    if out is None:
        ext = ".mp4" if animation.writers.is_available("ffmpeg") else ".gif"
        out = run_dir / f"particles{ext}"
    out = Path(out)
    if out.suffix == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise ValueError(f"{out}: MP4 needs ffmpeg on PATH; ask for a .gif instead")
        writer = animation.FFMpegWriter(fps=fps)
    elif out.suffix == ".gif":
        writer = animation.PillowWriter(fps=fps)
    else:
        raise ValueError(f"{out}: the animation must be a .mp4 or a .gif file")
    film.save(out, writer=writer, dpi=dpi)
    plt.close(fig)
    return out


def _color_values(frame: dict, color: str) -> np.ndarray:
    if color == "pressure":
        return np.asarray(frame["pressure"], float)
    return np.sqrt(np.sum(np.asarray(frame["velocity"], float) ** 2, axis=-1))


def _size(frames) -> float:
    n = frames[0]["position"].shape[0]
    return float(np.clip(6000.0 / n, 1.0, 40.0))
