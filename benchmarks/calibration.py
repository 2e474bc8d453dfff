"""Gradient calibration against the Faltinsen record: cost of a gradient, and what the two
tiers reach.

    python benchmarks/calibration.py gradient [--dx 0.02] [--duration 2] [--repeat 3]
        [--params numerics.alpha ...] [--counts 1 2 ...] [--kinds ...] [--json]
        one misfit (forward run) against one misfit + gradient in --params: reverse mode
        (checkpointed per output interval and per step, then per interval only:
        ``remat_steps`` of Simulation.gradient_series) and forward mode (one tangent per
        parameter carried with the run, ``ad_mode = "forward"`` of the calibration), each in
        a fresh process, the processes run in turn --repeat times: compile time, best run
        time over the repeats, peak RSS.
    python benchmarks/calibration.py fit [--dx 0.02] [--window 0 5] [--iterations 10]
                                         [--learning-rate 0.3] [--check-dx 0.01] [--json]
        calibrates numerics.alpha of the SPH scene and modal.damping of the linear and
        second-order models on the window, reports RMS error and correlation before and
        after on the window and on the held-out rest of the record (to 9.9 s), and runs the
        calibrated viscosity at --check-dx too (same alpha, and the alpha that keeps the
        artificial kinematic viscosity nu = alpha h c0 / 8 of the calibrated run).

    python benchmarks/calibration.py transfer [--param damping.breadth=0.2]
                                              [--set numerics.laminar_viscosity=true ...]
                                              [--dx 0.02] [--window 0 5] [--iterations 6]
                                              [--check-dx 0.04 0.01] [--json]
        calibrates one physical parameter (default the tank breadth b of the boundary-layer
        damping, PHYSICS_NOTES s.3: the Faltinsen tank's breadth is not in the record) on the
        window at --dx with alpha held at the scene's value, then runs the start and the
        calibrated value, without refitting, at each --check-dx: RMS error and correlation
        on the window and on the held-out rest of the record (to 9.9 s) (issue 20, item 3).

Runs go to runs/bench_calibration/. ``--json`` writes docs/calibration_<part>.json
(``--json FILE``: that file).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

# isort: off
import jaxslosh  # noqa: E402  (before jax: 64-bit types, compilation-cache settings)
import jax  # noqa: E402
import numpy as np  # noqa: E402
# isort: on

from _report import report  # noqa: E402  (benchmarks/_report.py)

CONFIG = "configs/faltinsen_T1.3.toml"
OUT = Path("runs/bench_calibration")


def _measure(kind: str, dx: float, duration: float, params: tuple[str, ...]) -> dict:
    """In this process: compile and run one misfit (kind = forward) or misfit + gradient in
    ``params`` (kind = gradient: reverse mode, steps rematerialised; gradient_interval: per
    interval only; gradient_forward_mode: forward mode). The forward run and forward mode take
    the forward run's loops, reverse mode the gradient mode's scans (Simulation.gradient_series)."""
    from jaxslosh.output.records import load_record, resolve_record
    from jaxslosh.studies.calibration import (
        forward_value_and_grad,
        misfit_of,
        scene_value,
        sph_series_fn,
    )
    from jaxslosh.studies.run import make_simulation

    scene = jaxslosh.load_scene(CONFIG, {"numerics.dx": dx, "run.duration": duration})
    sim = make_simulation(scene, energy_budget=False)   # as the misfit: no energy budget
    n_out = sim.n_outputs
    times = np.arange(n_out + 1) * scene.run.output_interval
    t_rec, eta_rec = load_record(resolve_record(scene.record.file, scene.source))
    keep = t_rec <= times[-1]
    # The forward run and the forward-mode derivative in the forward run's own loops (while
    # loops, the list loop-invariant between rebuilds); reverse mode needs the scans.
    series = sph_series_fn(sim, params, n_out, 0, remat_steps=kind == "gradient",
                           forward_loop=kind in ("forward", "gradient_forward_mode"))

    def loss(values, nbrs):
        elevation, info = series(values, nbrs)
        return misfit_of(times, elevation, t_rec[keep], eta_rec[keep]), info

    sys_ = sim.system
    start = sys_.all_positions(sys_.initial_position)
    # Capacity of a moving flow (the calibration takes that of its forward run): 1.3 x still.
    nbrs = sys_.neighbors.allocate(start)
    nbrs = sys_.neighbors.allocate(start, int(np.ceil(1.3 * nbrs.max_occupancy)))
    gradient = kind.startswith("gradient")
    if kind == "gradient_forward_mode":
        fn = forward_value_and_grad(loss)
    else:
        fn = jax.value_and_grad(loss, has_aux=True) if gradient else loss
    x = np.array([scene_value(scene, n) for n in params], np.float32)
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(x, nbrs).compile()
    t_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = jax.block_until_ready(compiled(x, nbrs))
    t_run = time.perf_counter() - t0
    if gradient:
        (value, info), grad = out
        grad = [float(g) for g in np.asarray(grad)]
    else:
        value, info = out
        grad = None
    return dict(kind=kind, params=list(params), dx=dx, duration_s=duration,
                n_fluid=sys_.n_fluid,
                steps=n_out * sys_.steps_per_output, outputs=n_out,
                neighbor_slots=int(nbrs.max_occupancy), compile_s=round(t_compile, 1),
                run_s=round(t_run, 1), misfit_rms_m=float(np.sqrt(value)), gradient=grad,
                overflow=bool(info["overflow"]),
                rebuilds=int(np.sum(info["health"]["health/rebuilds"])),
                peak_rss_gib=round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 2))


KINDS = ("forward", "gradient", "gradient_interval", "gradient_forward_mode")


def gradient_part(args) -> list[dict]:
    """Each kind in a fresh process, the kinds in turn ``--repeat`` times (the machine's
    drift hits them alike); each kind's best run. With ``--counts`` the gradient kinds are
    measured for the first n of ``--params`` for each n (one forward run serves them all)."""
    best: dict[tuple, dict] = {}
    kinds = [k for k in args.kinds if k != "forward"]
    counts = args.counts or [len(args.params)]
    jobs = [("forward", tuple(args.params[:1]))] + [
        (kind, tuple(args.params[:n])) for n in counts for kind in kinds]
    for _ in range(args.repeat):
        for kind, params in jobs:
            cmd = [sys.executable, __file__, "_measure", kind, "--dx", str(args.dx),
                   "--duration", str(args.duration), "--params", *params]
            done = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ))
            if done.returncode != 0:
                sys.exit(f"{kind} failed:\n{done.stderr[-3000:]}")
            row = json.loads(done.stdout.strip().splitlines()[-1])
            print(row, flush=True)
            key = (kind, params)
            if key not in best or row["run_s"] < best[key]["run_s"]:
                best[key] = row
    fwd = best[jobs[0]]
    for key in jobs[1:]:
        g = best[key]
        g["ratio_to_forward"] = round(g["run_s"] / fwd["run_s"], 2)
        print(f"{key[0]} ({len(key[1])} parameters) / forward: run time "
              f"{g['ratio_to_forward']:.2f}x, peak RSS {g['peak_rss_gib']:.2f} / "
              f"{fwd['peak_rss_gib']:.2f} GiB")
    return [best[k] for k in jobs]


def fit_part(args) -> list[dict]:
    from jaxslosh.studies.calibration import calibrate

    window = tuple(args.window)
    rows = []
    base = jaxslosh.load_scene(CONFIG, {"numerics.dx": args.dx})
    t0 = time.perf_counter()
    sph = calibrate(base, params=["numerics.alpha"], window=window,
                    iterations=args.iterations, learning_rate=args.learning_rate,
                    out=OUT / f"sph_dx{args.dx:g}")
    wall = time.perf_counter() - t0
    rows += _rows(f"SPH dx {args.dx:g}", "numerics.alpha", sph, wall)
    for model in ("linear", "second_order"):
        scene = jaxslosh.load_scene(CONFIG, {"model": model})
        t0 = time.perf_counter()
        res = calibrate(scene, params=["modal.damping=0.005"], window=window,
                        iterations=args.iterations + 10, learning_rate=args.learning_rate,
                        out=OUT / model)
        rows += _rows(model, "modal.damping", res, time.perf_counter() - t0)
    alpha = sph.calibrated["numerics.alpha"]
    if args.check_dx:
        from jaxslosh.output.records import compare, load_record, resolve_record
        from jaxslosh.studies.run import run

        fine = jaxslosh.load_scene(CONFIG, {"numerics.dx": args.check_dx})
        t_rec, eta_rec = load_record(resolve_record(fine.record.file, fine.source))
        ratio = base.smoothing_length * base.sound_speed / (fine.smoothing_length
                                                            * fine.sound_speed)
        for label, a in (("start alpha", fine.numerics.alpha), ("same alpha", alpha),
                         ("same nu", alpha * ratio)):
            scene = fine.replace(**{"numerics.alpha": a})
            t0 = time.perf_counter()
            res = run(scene, OUT / f"check_dx{args.check_dx:g}_alpha{a:.4g}", plot=False)
            w = time.perf_counter() - t0
            fit = compare(res.probe_time, res.elevation[:, 0], t_rec, eta_rec, *window)
            held = compare(res.probe_time, res.elevation[:, 0], t_rec, eta_rec, window[1], 9.9)
            rows.append(dict(model=f"SPH dx {args.check_dx:g} ({label})", param="numerics.alpha",
                             start="", calibrated=round(a, 5), fit_rms_m=fit["rms"],
                             fit_r=fit["correlation"], holdout_rms_m=held["rms"],
                             holdout_r=held["correlation"], wall_s=round(w, 1)))
    return rows


def transfer_part(args) -> list[dict]:
    from jaxslosh.output.records import compare, load_record, resolve_record
    from jaxslosh.scene import parse_override
    from jaxslosh.studies.calibration import calibrate, parse_param
    from jaxslosh.studies.run import run

    window = tuple(args.window)
    name, _ = parse_param(args.param)
    overrides = dict(parse_override(o) for o in args.set)
    base = jaxslosh.load_scene(CONFIG, {**overrides, "numerics.dx": args.dx})
    t0 = time.perf_counter()
    res = calibrate(base, params=[args.param], window=window, iterations=args.iterations,
                    learning_rate=args.learning_rate, out=OUT / f"transfer_dx{args.dx:g}")
    rows = _rows(f"SPH dx {args.dx:g}", name, res, time.perf_counter() - t0)
    for dx in args.check_dx:
        for label, value in (("start", res.start[name]), ("calibrated", res.calibrated[name])):
            scene = jaxslosh.load_scene(CONFIG, {**overrides, "numerics.dx": dx, name: value})
            t_rec, eta_rec = load_record(resolve_record(scene.record.file, scene.source))
            t0 = time.perf_counter()
            r = run(scene, OUT / f"transfer_check_dx{dx:g}_{label}", progress=False,
                    plot=False)
            w = time.perf_counter() - t0
            fit = compare(r.probe_time, r.elevation[:, 0], t_rec, eta_rec, *window)
            held = compare(r.probe_time, r.elevation[:, 0], t_rec, eta_rec, window[1], 9.9)
            whole = compare(r.probe_time, r.elevation[:, 0], t_rec, eta_rec, 0.0, 9.9)
            rows.append(dict(model=f"SPH dx {dx:g} ({label}, not refitted)", param=name,
                             start=res.start[name], calibrated=round(value, 6),
                             fit_rms_m=fit["rms"], fit_r=fit["correlation"],
                             holdout_rms_m=held["rms"], holdout_r=held["correlation"],
                             whole_rms_m=whole["rms"], wall_s=round(w, 1)))
            print(rows[-1], flush=True)
    return rows


def _rows(label, name, res, wall) -> list[dict]:
    out = []
    for when in ("before", "after"):
        m = res.metrics[when]
        out.append(dict(model=f"{label} ({when})", param=name, start=res.start[name],
                        calibrated=res.calibrated[name] if when == "after" else res.start[name],
                        fit_rms_m=m["fit_rms"], fit_r=m["fit_correlation"],
                        holdout_rms_m=m["holdout_rms"], holdout_r=m["holdout_correlation"],
                        wall_s=round(wall, 1) if when == "after" else "",
                        iterations=len(res.history["loss"]) - 1,
                        mean_gradient_s=round(float(np.mean(res.history["wall_s"][1:])), 1)
                        if len(res.history["wall_s"]) > 1 else ""))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("part", choices=["gradient", "fit", "transfer", "_measure"])
    p.add_argument("kind", nargs="?", default=None, help=argparse.SUPPRESS)
    p.add_argument("--dx", type=float, default=0.02)
    p.add_argument("--duration", type=float, default=2.0)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--window", type=float, nargs=2, default=[0.0, 5.0])
    p.add_argument("--iterations", type=int, default=6)
    p.add_argument("--learning-rate", type=float, default=0.3)
    p.add_argument("--check-dx", type=float, nargs="+", default=None,
                   help="fit: one dx (default 0.01; 0 to skip); transfer: the dx values "
                        "(default 0.04 0.01)")
    p.add_argument("--param", default="damping.breadth=0.2", help="transfer: the parameter "
                   "(name or name=start)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="transfer: scene overrides (repeatable)")
    p.add_argument("--params", nargs="+", default=["numerics.alpha"],
                   help="gradient: the parameters differentiated (default numerics.alpha)")
    p.add_argument("--kinds", nargs="+", default=list(KINDS[1:]), choices=KINDS,
                   help="gradient: the gradient kinds measured beside the forward run")
    p.add_argument("--counts", type=int, nargs="+", default=None,
                   help="gradient: measure with the first n of --params for each n "
                        "(default: all of them)")
    p.add_argument("--json", nargs="?", const=True, default=None, metavar="FILE",
                   help="write the rows to FILE (default docs/calibration_<part>.json)")
    args = p.parse_args()
    if args.part == "_measure":
        print(json.dumps(_measure(args.kind, args.dx, args.duration, tuple(args.params))))
        return
    if args.part == "transfer":
        args.check_dx = args.check_dx or [0.04, 0.01]
        rows = transfer_part(args)
    else:
        args.check_dx = (args.check_dx or [0.01])[0]
        rows = gradient_part(args) if args.part == "gradient" else fit_part(args)
    path = (args.json if isinstance(args.json, str)
            else Path("docs") / f"calibration_{args.part}.json")
    report(rows, path if args.json else None)


if __name__ == "__main__":
    main()
