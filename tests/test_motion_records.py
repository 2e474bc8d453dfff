"""Motion from records (jaxslosh.motion.tabulated, .readers): the interpolant's derivatives
against a sine's, a record of a harmonic scene's own motion reproducing that scene's probe
series (modal tier and SPH), the readers of each format, one-line errors naming the file and
line, and the gradient of a probe misfit with respect to the record's scale."""

import math

import numpy as np
import pytest

from helpers import make_scene, make_scene_dict
from jaxslosh import cli
from jaxslosh.modal import output_times, probe_elevation, solve_modal
from jaxslosh.motion import (
    MotionRecordError,
    make_motion,
    read_dualsphysics,
    read_openfoam,
    read_table,
    tabulated,
)
from jaxslosh.scene import SceneError, scene_from_dict

OMEGA = 2 * math.pi * 1.0      # rad/s, a 1 Hz sine
DT = 0.01                      # s, sample spacing


def test_interpolant_derivatives_match_a_sine():
    """The C2 cubic spline through samples of sin(omega t) every dt: away from the two end
    intervals its value, rate and acceleration are within the interpolation error of a
    cubic spline, (omega dt)^4 / 384, (omega dt)^3 / 24 and (omega dt)^2 / 12 of the
    amplitudes A, A omega, A omega^2 (here 1e-5, 1e-5, 3.3e-4), with a factor 2 margin."""
    t = np.arange(0.0, 3.0 + DT / 2, DT)
    q = tabulated(t, np.sin(OMEGA * t))
    s = np.linspace(2 * DT, 3.0 - 2 * DT, 2001)
    value, rate, acc = q.kinematics(s)
    wh = OMEGA * DT
    assert np.max(np.abs(value - np.sin(OMEGA * s))) < 2 * wh**4 / 384
    assert np.max(np.abs(rate / OMEGA - np.cos(OMEGA * s))) < 2 * wh**3 / 24
    assert np.max(np.abs(acc / OMEGA**2 + np.sin(OMEGA * s))) < 2 * wh**2 / 12
    # the acceleration is continuous across the knots (C2): no jumps between samples
    knots = t[5:-5]
    left, right = q.kinematics(knots - 1e-9)[2], q.kinematics(knots + 1e-9)[2]
    assert np.max(np.abs(left - right)) < 1e-6 * OMEGA**2


def test_rate_and_acceleration_columns_are_used():
    """Where a record gives rate and acceleration columns, the frame forces use them (their
    own splines), not derivatives of the angle: a record whose columns disagree with its angle
    returns the columns."""
    t = np.arange(0.0, 2.0 + DT / 2, DT)
    q = tabulated(t, np.sin(OMEGA * t), rate=np.full_like(t, 0.3),
                  acceleration=np.full_like(t, -0.7))
    _, rate, acc = q.kinematics(np.array([0.333, 1.5]))
    assert np.allclose(rate, 0.3) and np.allclose(acc, -0.7)


def test_cutoff_filters_noise_before_differentiating():
    """A sine with 1 % white noise at 1 kHz: twice-differentiated raw, the acceleration is
    swamped (noise x (omega dt)^-2); with motion.cutoff = 5 Hz it is within 5 % of A omega^2."""
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 4.0, 0.001)
    noisy = np.sin(OMEGA * t) + 0.01 * rng.normal(size=t.size)
    s = np.linspace(0.5, 3.5, 500)
    raw = tabulated(t, noisy).kinematics(s)[2]
    filtered = tabulated(t, noisy, cutoff=5.0).kinematics(s)[2]
    exact = -OMEGA**2 * np.sin(OMEGA * s)
    assert np.max(np.abs(raw - exact)) > OMEGA**2
    assert np.max(np.abs(filtered - exact)) < 0.05 * OMEGA**2


HARMONIC = {"amplitude": 0.01, "frequency_ratio": 0.8, "start": "rest"}


def _record_of(scene, path, dt=0.005, rates=False):
    """Write the scene's own surge as a record (t, x[, x_rate, x_acceleration]) CSV."""
    motion = make_motion(scene)
    t = np.arange(0.0, scene.run.duration + dt / 2, dt)
    x = np.array([motion.surge(float(s)) for s in t])
    cols = ["t", "x"]
    data = [t, x]
    if rates:
        from jaxslosh.runtime import float64

        with float64():
            import jax.numpy as jnp

            kin = [motion.surge_kinematics(jnp.asarray(s)) for s in t]
        data += [np.array([float(k[1]) for k in kin]), np.array([float(k[2]) for k in kin])]
        cols += ["x_rate", "x_acceleration"]
    np.savetxt(path, np.stack(data, 1), delimiter=",", header=",".join(cols), comments="")
    return cols


def _record_scene(harmonic_scene_dict, path, cols, **extra):
    data = dict(harmonic_scene_dict)
    data.pop("surge")
    data["motion"] = {"file": str(path), "columns": cols, **extra}
    return scene_from_dict(data)


def test_record_reproduces_the_harmonic_modal_run(tmp_path):
    """Linear modal theory under a record of the scene's own surge sampled every 5 ms (values
    only: the spline's derivatives drive it) equals the harmonic run to the interpolation
    error, (omega dt)^2 / 12 = 4e-5 of the forcing: within 1e-4 of the peak elevation."""
    data = make_scene_dict(surge=HARMONIC, model="linear",
                           run={"duration": 4.0, "output_interval": 0.01})
    harmonic = scene_from_dict(data)
    cols = _record_of(harmonic, tmp_path / "surge.csv")
    recorded = _record_scene(data, tmp_path / "surge.csv", cols)
    times = output_times(harmonic)
    a = np.asarray(probe_elevation(harmonic, solve_modal(harmonic, times)))
    b = np.asarray(probe_elevation(recorded, solve_modal(recorded, times)))
    assert np.max(np.abs(a)) > 5e-3
    assert np.max(np.abs(a - b)) < 1e-4 * np.max(np.abs(a))


def test_record_reproduces_the_harmonic_sph_run(tmp_path):
    """SPH (the small test tank at dx = 0.025, float64, the same fixed dt) under a record of the
    scene's own surge with its rate and acceleration columns, every 5 ms: the probe series of
    0.6 s equals the harmonic run's within 1 % of its peak (the acceleration between samples
    is the spline's of the exact column values, error (omega dt)^4 / 384 ~ 1e-9; the rest is
    the sensitivity of the particle flow to round-off)."""
    import jaxslosh

    data = make_scene_dict(surge=HARMONIC, numerics={"dt": 2e-4},
                           run={"duration": 0.6, "output_interval": 0.02,
                                "energy_budget": False})
    harmonic = scene_from_dict(data)
    cols = _record_of(harmonic, tmp_path / "surge.csv", rates=True)
    recorded = _record_scene(data, tmp_path / "surge.csv", cols)
    a = jaxslosh.run(harmonic, out=tmp_path / "h", progress=False, plot=False).elevation
    b = jaxslosh.run(recorded, out=tmp_path / "r", progress=False, plot=False).elevation
    assert np.max(np.abs(a)) > 2e-3
    assert np.max(np.abs(a - b)) < 0.01 * np.max(np.abs(a))


# ---------------------------------------------------------------------------- readers
def _samples(n=50, dt=0.02):
    t = np.arange(n) * dt
    return t, 0.01 * np.sin(3.0 * t), 0.004 * np.sin(2.0 * t), 2.0 * np.sin(2.5 * t)  # deg


def test_table_reader_columns_units_and_skips(tmp_path):
    t, x, z, deg = _samples()
    lines = ["# a comment", "time x skipped theta_deg"] + [
        f"{a:.6f} {b:.8f} 99 {c:.8f}" for a, b, c in zip(t, x, deg, strict=True)]
    (tmp_path / "m.txt").write_text("\n".join(lines) + "\n")
    rec = read_table(tmp_path / "m.txt", ("t", "x", "", "theta"), "deg")
    assert np.allclose(rec.time, t, atol=1e-6) and np.allclose(rec.columns["x"], x, atol=1e-8)
    assert np.allclose(rec.columns["theta"], np.radians(deg), atol=1e-8)
    assert rec.degrees_of_freedom() == ("x", "theta")


def test_dualsphysics_reader(tmp_path):
    """mvrectfile t;x;y;z (y dropped) and mvrotfile t;angle in degrees about +y (theta =
    -angle: a positive DualSPHysics angle about +y lowers the +x wall)."""
    t, x, z, deg = _samples()
    (tmp_path / "rect.csv").write_text("time;posx;posy;posz\n" + "\n".join(
        f"{a};{b};0.5;{c}" for a, b, c in zip(t, x, z, strict=True)))
    (tmp_path / "rot.csv").write_text("time;angle\n" + "\n".join(
        f"{a};{c}" for a, c in zip(t, deg, strict=True)))
    rec = read_dualsphysics(tmp_path / "rect.csv", tmp_path / "rot.csv")
    assert np.allclose(rec.columns["x"], x) and np.allclose(rec.columns["z"], z)
    assert np.allclose(rec.columns["theta"], -np.radians(deg))
    scene = make_scene(surge=None, motion={"file": str(tmp_path / "rect.csv"),
                                           "rotation_file": str(tmp_path / "rot.csv"),
                                           "format": "dualsphysics"},
                       run={"duration": 0.9, "output_interval": 0.02})
    motion = make_motion(scene)
    assert motion.surge is not None and motion.heave is not None and motion.pitch is not None
    assert float(motion.heave(0.4)) == pytest.approx(0.004 * math.sin(0.8), abs=1e-6)


def test_openfoam_reader(tmp_path):
    """tabulated6DoFMotion: N ( (t ((x y z) (rx ry rz))) ... ), rotations in degrees; surge x,
    heave z, theta = -ry."""
    t, x, z, deg = _samples()
    body = "\n".join(f"({a} (({b} 0 {c}) (0.1 {d} 0)))"
                     for a, b, c, d in zip(t, x, z, deg, strict=True))
    (tmp_path / "6dof.dat").write_text(f"// written by a test\n{len(t)}\n(\n{body}\n)\n")
    rec = read_openfoam(tmp_path / "6dof.dat")
    assert np.allclose(rec.columns["x"], x) and np.allclose(rec.columns["z"], z)
    assert np.allclose(rec.columns["theta"], -np.radians(deg))
    scene = make_scene(surge=None, motion={"file": str(tmp_path / "6dof.dat"),
                                           "format": "openfoam"},
                       run={"duration": 0.9, "output_interval": 0.02})
    assert make_motion(scene).pitch is not None


def _check_one_line(tmp_path, capsys, scene_toml: str, *needles):
    path = tmp_path / "scene.toml"
    path.write_text(scene_toml)
    assert cli.main(["check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in err, (n, err)


SCENE = """name = "m"
[tank]
length = 0.8
height = 0.6
[fluid]
depth = 0.3
[numerics]
dx = 0.05
[motion]
file = "{file}"
columns = ["t", "x"]
{extra}
[run]
duration = {duration}
output_interval = 0.02
"""


@pytest.mark.parametrize("rows, duration, needles", [
    (["t,x", "0,0", "0.1,0.001", "0.2,0.002,7", "0.3,0.001"], 0.2, [":4:", "3 columns"]),
    (["t,x", "0,0", "0.1,0.001", "0.1,0.002", "0.3,0.001"], 0.2, [":4:", "does not increase"]),
    (["t,x", "0,0", "0.1,0.001", "0.2,0.002", "0.3,0.001"], 0.5,
     [":5:", "covers 0-0.3 s", "0-0.5 s"]),
    (["t,x", "0,0", "0.1,0.001", "0.2,abc", "0.3,0.001"], 0.2, [":4:", "not a row of numbers"]),
])
def test_bad_record_gets_one_line_naming_file_and_line(tmp_path, capsys, rows, duration,
                                                        needles):
    (tmp_path / "rec.csv").write_text("\n".join(rows) + "\n")
    _check_one_line(tmp_path, capsys, SCENE.format(file=tmp_path / "rec.csv", extra="",
                                                   duration=duration),
                    "motion.file", "rec.csv", *needles)


def test_record_and_table_on_one_degree_of_freedom_is_an_error(tmp_path):
    (tmp_path / "rec.csv").write_text("t,x\n0,0\n0.1,0.001\n0.2,0.002\n0.3,0.001\n")
    with pytest.raises(SceneError, match=r"motion.file: .* moves x .* \[surge\]"):
        make_scene(surge=HARMONIC, motion={"file": str(tmp_path / "rec.csv")})
    with pytest.raises(SceneError, match=r"motion.columns\[1\]: 'y'"):
        make_scene(surge=None, motion={"file": str(tmp_path / "rec.csv"),
                                       "columns": ["t", "y"]})
    with pytest.raises(MotionRecordError):
        read_table(tmp_path / "missing.csv", ("t", "x"))
    (tmp_path / "uneven.csv").write_text("t,x\n0,0\n0.1,0.001\n0.15,0.002\n0.3,0.001\n")
    with pytest.raises(SceneError, match="motion.cutoff: the low-pass filter needs uniformly"):
        make_scene(surge=None, motion={"file": str(tmp_path / "uneven.csv"), "cutoff": 5.0},
                   run={"duration": 0.2, "output_interval": 0.02})


# ---------------------------------------------------------------------------- gradients
def test_gradient_with_respect_to_the_record_scale(tmp_path):
    """dL/d(scale) of a probe misfit under a surge record (SPH, the small tank at dx = 0.05,
    0.3 s, exact adjoint) and in the linear modal tier against central differences with a
    0.1 % step: within 5 % (SPH; the smoothness argument of test_calibration) and 1e-4
    (modal, a linear ODE). The record the misfit compares with is the run at scale 1.2."""
    from jaxslosh.studies.calibration import modal_misfit, sph_misfit

    data = make_scene_dict(surge=HARMONIC, numerics={"dx": 0.05},
                           run={"duration": 0.3, "output_interval": 0.02})
    cols = _record_of(scene_from_dict(data), tmp_path / "surge.csv")
    scene = _record_scene(data, tmp_path / "surge.csv", cols)
    t_rec = np.asarray(output_times(scene))
    for tier in ("modal", "sph"):
        if tier == "modal":
            sc = scene.replace(model="linear")
            target = np.asarray(probe_elevation(sc, solve_modal(
                sc.replace(**{"motion.scale": 1.2}), t_rec)))[:, 0]
            misfit = modal_misfit(sc, t_rec, target, (0.0, 0.3), names=("motion.scale",))
        else:
            import jaxslosh

            sc = scene
            target = jaxslosh.run(sc.replace(**{"motion.scale": 1.2}), out=tmp_path / "t",
                                  progress=False, plot=False).elevation[:, 0]
            misfit = sph_misfit(sc, t_rec, target, ("motion.scale",), (0.0, 0.3),
                                segment=None)
        loss, grad, _ = misfit.value_and_grad([1.0])
        fd = (misfit.value([1.001]) - misfit.value([0.999])) / 0.002
        assert loss > 0 and grad[0] < 0, tier      # scale 1 is below the target's 1.2
        assert grad[0] == pytest.approx(fd, rel=0.05 if tier == "sph" else 1e-4), tier
