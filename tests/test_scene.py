"""Scene validation: every bad field fails before compute with one line naming it."""

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import make_scene, make_scene_dict
from jaxslosh.scene import SceneError, load_scene, scene_from_dict, scene_to_toml

CONFIGS = sorted((Path(__file__).parents[1] / "configs").rglob("*.toml"))

BAD = [
    # (change, field named in the message)
    (dict(tank={"length": -1.0}), "tank.length"),
    (dict(tank={"height": 0.0}), "tank.height"),
    (dict(tank={"length": "long"}), "tank.length"),
    (dict(tank={"ceiling": 1}), "tank.ceiling"),
    (dict(fluid={"depth": 0.7}), "fluid.depth"),                 # deeper than the tank
    (dict(fluid={"depht": 0.3}), "fluid.depht"),                 # unknown key
    (dict(probes={"x": [0.05, 0.9]}), "probes.x[1]"),            # outside the 0.8 m tank
    (dict(probes={"x": 0.05}), "probes.x"),                      # not a list
    (dict(sensors={"positions": [[0.4, 0.2]]}), "sensors.positions[0]"),   # not on a wall
    (dict(sensors={"positions": [[0.4, 0.6]]}), "sensors.positions[0]"),   # ceiling, none
    (dict(sensors={"positions": [[0.4]]}), "sensors.positions"),
    (dict(surge={"amplitude": 0.01}), "surge.frequency"),        # no frequency given
    (dict(surge={"amplitude": 0.01, "period": 1.0, "frequency": 3.0}), "surge.frequency"),
    (dict(surge={"amplitude": -0.01, "period": 1.0}), "surge.amplitude"),
    (dict(surge={"amplitude": 0.01, "period": 1.0, "start": "now"}), "surge.start"),
    (dict(pitch={"amplitude_deg": 2.0, "period": 1.0, "center": "top"}), "pitch.center"),
    (dict(numerics={"dx": 0.2}), "numerics.dx"),                 # too coarse for the depth
    (dict(numerics={"dtype": "float16"}), "numerics.dtype"),
    (dict(numerics={"dt": 0.01}), "numerics.dt"),                # above the CFL limit
    (dict(numerics={"sound_speed": 20.0, "mach": 0.1}), "numerics.sound_speed"),
    (dict(numerics={"cfl": 0.9}), "numerics.cfl"),
    (dict(run={"duration": 0.21}), "run.duration"),              # not a whole output count
    (dict(run={"snapshot_interval": 0.03}), "run.snapshot_interval"),
    (dict(run=None), "run"),                                     # missing section
    (dict(model="fem"), "model"),
    (dict(colour="blue"), "colour"),
    (dict(record={"file": "x.csv", "probe": 3}), "record.probe"),
]


@pytest.mark.parametrize("change,field", BAD, ids=[f for _, f in BAD])
def test_bad_scene_names_the_field(change, field):
    with pytest.raises(SceneError) as err:
        scene_from_dict(make_scene_dict(**change))
    msg = str(err.value)
    assert msg.startswith(field + ":") or msg.startswith(field + " ") or f"{field}:" in msg
    assert "\n" not in msg


def test_unknown_key_suggests_the_closest():
    with pytest.raises(SceneError, match="did you mean 'depth'"):
        scene_from_dict(make_scene_dict(fluid={"depht": 0.3}))


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_shipped_configs_load_and_round_trip(path, tmp_path):
    scene = load_scene(path)
    again = tmp_path / "again.toml"
    again.write_text(scene_to_toml(scene))
    back = load_scene(again)
    # Every table and key survives the round trip (only the source path differs), and
    # writing the reloaded scene gives the same TOML again.
    assert dataclasses.replace(back, source=scene.source) == scene
    assert scene_to_toml(back) == scene_to_toml(scene)


def test_overrides_replace_the_alternative_keys():
    scene = make_scene(surge={"amplitude": 0.01, "period": 1.0})
    other = scene.replace(**{"surge.frequency_ratio": 0.9})
    assert other.surge.period is None
    assert abs(other.motion_frequency(other.surge) - 0.9 * other.omega1) < 1e-12


def test_cli_reports_bad_input_in_one_line_without_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text((CONFIGS[0]).read_text().replace("depth = 0.6", "depth = -0.6"))
    for cmd in (["check", str(bad)], ["run", str(bad)],
                ["run", str(CONFIGS[0]), "--set", "probes.x=[2.5]"],
                ["run", str(CONFIGS[0]), "--set", "numerics.nope=1"],
                ["run", str(tmp_path / "missing.toml")]):
        proc = subprocess.run([sys.executable, "-m", "jaxslosh", *cmd], capture_output=True,
                              text=True, timeout=120)
        assert proc.returncode == 2, proc.stderr
        lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("jaxslosh: error:"), proc.stderr
        assert "Traceback" not in proc.stderr


def test_valid_scene_resolves_derived_quantities():
    scene = make_scene(surge={"amplitude": 0.01, "frequency_ratio": 0.9})
    assert scene.sound_speed == pytest.approx((9.81 * 0.3) ** 0.5 / 0.1)
    assert scene.wall_layers == 4  # 3h = 3.9 dx needs four layers
    assert scene.pitch_center == (0.4, 0.0)
