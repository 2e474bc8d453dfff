"""Gradient calibration (jaxslosh.studies.calibration): adjoint gradients against central finite
differences, finite gradients through a breaking run, recovery of a known alpha from a
synthetic record, the modal tier, calibration.h5 and the command line."""

import subprocess
import sys

import h5py
import numpy as np
import pytest

import jaxslosh
from jaxslosh.scene import load_scene
from jaxslosh.studies.calibration import (
    CalibrationError,
    calibrate,
    make_misfit,
    parse_param,
    resolved_ad_mode,
)

CONFIG = "configs/faltinsen_T1.3.toml"


def coarse(**overrides):
    """The Faltinsen scene at dx = 0.05 (420 fluid particles), float64 so that central
    differences resolve the derivative (float32 round-off would dominate them)."""
    base = {"numerics.dx": 0.05, "run.duration": 1.0, "numerics.dtype": "float64"}
    return load_scene(CONFIG, {**base, **overrides})


def central_difference(misfit, values, i, rel=1e-3):
    p = np.asarray(values, float)
    dp = np.zeros_like(p)
    dp[i] = rel * p[i]
    return (misfit.value(p + dp) - misfit.value(p - dp)) / (2 * dp[i])


def test_gradient_matches_central_differences():
    """dL/dalpha, dL/dbeta, dL/dc0 and dL/d(wall_viscosity) of a 1 s run (about 3000 steps,
    with neighbour rebuilds; one adjoint segment, so the exact derivative) against central
    differences with a 0.1 % step: within 5 %. The misfit is smooth in the
    parameters except at kernel-support crossings (a jump in the second derivative of W: W
    and grad W vanish at the cut) and at the probe's sample crossings, so the two agree to
    about a percent."""
    misfit = make_misfit(coarse(), None,
                         ["numerics.alpha", "numerics.beta", "numerics.sound_speed",
                          "numerics.wall_viscosity"], window=(0.0, 1.0))
    values = [0.05, 0.1, 22.0, 1.0]
    loss, grad, info = misfit.value_and_grad(values)
    assert info["rebuilds"] > 0 and loss > 0
    for i, name in enumerate(misfit.names):
        fd = central_difference(misfit, values, i)
        assert grad[i] == pytest.approx(fd, rel=0.05), name


def test_smagorinsky_constant_is_calibratable_with_the_exact_derivative():
    """dL/dC_s of a 0.4 s resonant surge with the eddy viscosity on (forward mode, the default
    for one parameter) against central differences with a 0.1 % step: within 1 % (measured
    1e-7 over 0.6 s, both modes). With the eddy viscosity off the parameter is refused by
    name, by the misfit as by calibrate (a derivative that is zero by construction would
    otherwise stall a fit silently)."""
    scene = coarse(**{"run.duration": 0.4, "numerics.eddy_viscosity": "smagorinsky",
                      "surge.amplitude": 0.05, "surge.frequency_ratio": 1.0})
    misfit = make_misfit(scene, None, ["numerics.smagorinsky"], window=(0.0, 0.4))
    loss, grad, _ = misfit.value_and_grad([0.5])
    assert loss > 0 and grad[0] != 0
    assert grad[0] == pytest.approx(central_difference(misfit, [0.5], 0), rel=0.01)
    with pytest.raises(CalibrationError, match="numerics.smagorinsky"):
        make_misfit(scene.replace(**{"numerics.eddy_viscosity": "none"}), None,
                    ["numerics.smagorinsky"], window=(0.0, 0.4))


def test_forward_mode_equals_reverse_mode():
    """The two ways of taking the derivative (ad_mode) are the same derivative: d/d(alpha,
    delta) of a 1 s run with neighbour rebuilds, truncated every 0.5 s (the tangent reset where the
    adjoint is), forward mode (a run per tangent) against reverse mode, in float64: equal
    to 1e-9 relative (measured 7e-15 and 4e-14; the sums differ only in their order). With one
    parameter forward mode takes the single-tangent path; "auto" resolves by the count."""
    names = ["numerics.alpha", "numerics.delta"]
    grads = {}
    for mode in ("forward", "reverse"):
        misfit = make_misfit(coarse(), None, names, window=(0.0, 1.0), segment=0.5,
                             ad_mode=mode)
        assert misfit._state["ad_mode"] == mode
        loss, grads[mode], info = misfit.value_and_grad([0.05, 0.1])
        assert info["rebuilds"] > 0 and loss > 0
    assert np.all(grads["reverse"] != 0)
    np.testing.assert_allclose(grads["forward"], grads["reverse"], rtol=1e-9)
    one = make_misfit(coarse(), None, names[:1], window=(0.0, 1.0), segment=0.5)
    assert one._state["ad_mode"] == "forward"
    assert one.value_and_grad([0.05])[1][0] == pytest.approx(grads["forward"][0], rel=1e-9)
    assert [resolved_ad_mode("auto", k) for k in (1, 2, 3)] == ["forward", "forward",
                                                                 "reverse"]


def test_gradients_finite_through_rebuilds_and_breaking():
    """A resonant surge of 0.1 m (3 s): the waves break by the kinematic criterion (a particle
    faster than the mode-1 phase speed omega1 / k1 = 2.07 m/s), the neighbour list is rebuilt
    hundreds of times (and grows on overflow); every gradient of the exact (untruncated)
    adjoint stays finite."""
    scene = coarse(**{"run.duration": 3.0, "surge.amplitude": 0.1, "surge.frequency_ratio": 1.0})
    misfit = make_misfit(scene, None, ["numerics.alpha", "numerics.beta",
                                       "numerics.sound_speed"], window=(0.0, 3.0), segment=None)
    loss, grad, info = misfit.value_and_grad([0.02, 0.05, scene.sound_speed])
    assert np.isfinite(loss) and np.all(np.isfinite(grad)) and np.all(grad != 0)
    assert info["rebuilds"] > 100
    assert bool(info["finite"])


def test_breaking_scene_breaks(tmp_path):
    """The scene of the test above does break: max particle speed above the phase speed."""
    scene = coarse(**{"run.duration": 3.0, "surge.amplitude": 0.1, "surge.frequency_ratio": 1.0})
    res = jaxslosh.run(scene, out=tmp_path, progress=False, plot=False)
    k1 = np.pi / scene.tank.length
    assert res.health["max_speed"].max() > scene.omega1 / k1
    assert res.health["rebuilds"].sum() > 100


def synthetic_record(path, scene, alpha):
    res = jaxslosh.run(scene.replace(**{"numerics.alpha": alpha}), out=path / "truth",
                       progress=False, plot=False)
    csv = path / "synthetic.csv"
    np.savetxt(csv, np.column_stack([res.probe_time, res.elevation[:, 0]]), delimiter=",",
               header="t_s,eta_m")
    return csv


def test_synthetic_record_recovers_alpha(tmp_path):
    """A record made by the simulator itself at alpha = 0.1 (dx = 0.05, 1.2 s): starting from
    alpha = 0.04 (2.5x off), 8 Adam steps on log alpha (with the truncated adjoint, two 0.6 s
    segments) recover it within 10 % (measured 0.0977 at the best iterate). Without density
    diffusion, as measured (the gradient through it: the central-difference test)."""
    scene = coarse(**{"run.duration": 1.2, "numerics.density_diffusion": "none"})
    csv = synthetic_record(tmp_path, scene, 0.1)
    out = tmp_path / "cal"
    res = calibrate(scene, record=csv, params=["numerics.alpha=0.04"], window=(0.0, 1.2),
                    iterations=8, learning_rate=0.3, out=out, progress=False, evaluate=False,
                    segment=0.6)
    assert res.calibrated["numerics.alpha"] == pytest.approx(0.1, rel=0.10)
    assert res.history["loss"].min() < 0.1 * res.history["loss"][0]
    with h5py.File(out / "calibration.h5") as f:
        for key in ("history/loss", "history/numerics.alpha", "history/grad_numerics.alpha"):
            assert f[key].shape == (9,), key
        assert f.attrs["calibrated_numerics.alpha"] == res.calibrated["numerics.alpha"]


def modal_scene(damping=0.0):
    return load_scene(CONFIG, {"model": "linear", "modal.damping": damping})


def test_modal_damping_gradient_and_recovery(tmp_path):
    """Modal tier: dL/dxi through diffrax against central differences (1 %), and a synthetic
    record made at xi = 0.02 recovered from xi = 0.005 within 10 %."""
    from jaxslosh.modal import probe_elevation, solve_modal

    truth = modal_scene(0.02)
    times = np.arange(0, 10.0 + 1e-9, 0.02)
    eta = np.asarray(probe_elevation(truth, solve_modal(truth, times)))[:, 0]
    csv = tmp_path / "modal.csv"
    np.savetxt(csv, np.column_stack([times, eta]), delimiter=",")
    scene = modal_scene(0.005)
    misfit = make_misfit(scene, csv, ["modal.damping"], window=(0.0, 10.0))
    _, grad, _ = misfit.value_and_grad([0.01])
    assert grad[0] == pytest.approx(central_difference(misfit, [0.01], 0), rel=0.01)
    res = calibrate(scene, record=csv, params=["modal.damping"], window=(0.0, 10.0),
                    iterations=12, learning_rate=0.3, out=tmp_path / "cal", progress=False,
                    evaluate=False)
    assert res.calibrated["modal.damping"] == pytest.approx(0.02, rel=0.10)


@pytest.mark.parametrize("params, window, message", [
    (["numerics.gamma"], None, "--param numerics.gamma: not a calibratable parameter"),
    (["numerics.beta"], None, "--param numerics.beta: starts at 0.0"),
    (["modal.damping"], None, "--param modal.damping: not a parameter of model = 'sph'"),
    (["numerics.alpha=-1"], None,
     "--param numerics.alpha: starting value must be a positive finite number"),
    (["numerics.alpha", "numerics.alpha"], None, "--param: a parameter is given twice"),
    (["numerics.alpha"], (5.0, 2.0), "--window 5.0 2.0: needs 0 <= t0 < t1"),
    (["numerics.alpha"], (20.0, 30.0), "--window 20.0 30.0: fewer than two record points"),
])
def test_bad_calibration_input_names_the_option(params, window, message, tmp_path):
    with pytest.raises(CalibrationError) as err:
        calibrate(coarse(), params=params, window=window, out=tmp_path, progress=False)
    assert str(err.value).startswith(message), str(err.value)


def test_bad_ad_mode_names_the_option(tmp_path):
    with pytest.raises(CalibrationError) as err:
        calibrate(coarse(), params=["numerics.alpha"], out=tmp_path, progress=False,
                  ad_mode="backward")
    assert str(err.value).startswith("--ad-mode: 'backward' is not one of auto, forward, "
                                     "reverse"), str(err.value)


def test_parse_param():
    assert parse_param("numerics.alpha") == ("numerics.alpha", None)
    assert parse_param("numerics.beta=0.05") == ("numerics.beta", 0.05)


def test_cli_calibrate(tmp_path):
    """The command line: one Adam step at dx = 0.06 over 0.4 s writes calibration.h5 and both
    PNGs; an unknown parameter is one line on stderr and exit status 2."""
    out = tmp_path / "cli"
    cmd = [sys.executable, "-m", "jaxslosh", "calibrate", CONFIG, "--set", "numerics.dx=0.06",
           "--set", "run.duration=0.4", "--param", "numerics.alpha", "--window", "0", "0.4",
           "--iterations", "1", "--out", str(out), "--quiet"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "calibrated: numerics.alpha = " in done.stdout
    for name in ("calibration.h5", "loss.png", "probe.png", "before/results.h5",
                 "after/results.h5"):
        assert (out / name).is_file(), name
    assert (out / "probe.png").stat().st_size > 10_000
    with h5py.File(out / "calibration.h5") as f:
        assert f["history/loss"].shape == f["history/numerics.alpha"].shape == (2,)
        assert f["history/grad_numerics.alpha"].shape == (2,)
        assert f["after/elevation"].shape == f["after/time"].shape == (21,)
        assert f["record/time"].shape[0] > 100
        assert f.attrs["status"] == "completed"
        assert f.attrs["ad_mode"] == "forward"        # one parameter: "auto" takes forward
        for key in ("fit_rms", "fit_correlation", "holdout_rms", "holdout_correlation"):
            assert key in f["after"].attrs and key in f["before"].attrs, key
    bad = subprocess.run(cmd[:-8] + ["--param", "numerics.c0"], capture_output=True,
                         text=True, timeout=120)
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0
    assert "numerics.c0" in bad.stderr and "allowed" in bad.stderr
