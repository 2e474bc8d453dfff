"""Bad input, property-based (hypothesis): every invalid scene or command line fails with one
line naming the field, exit status 2, no traceback, and before any simulation is built.

Each example starts from a valid scene (the small test tank, with a surge, sensors and a
record) and breaks it in one generated way: a wrong type or an out-of-range value for any
declared key, an unknown key, a missing required key, impossible geometry (fluid deeper than
the tank), a probe or sensor outside the tank or off the walls, a fixed dt above the
stability limit, a dx too coarse for the depth, a missing or malformed record file, or a bad
command-line option. The scene goes through a TOML file and ``jaxslosh run`` (in-process,
with the simulation builders replaced by a function that fails the test if reached).
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from helpers import make_scene_dict
from jaxslosh import cli, modal
from jaxslosh.scene import scene_from_dict
from jaxslosh.scene.schema import _SECTIONS, _toml_key, _toml_value
from jaxslosh.sph.integrate import time_step_limit
from jaxslosh.studies import run as driver

SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])

BASE = make_scene_dict(surge={"amplitude": 0.01, "frequency_ratio": 0.9},
                       sensors={"positions": [[0.0, 0.1], [0.8, 0.2]]},
                       record={"file": "record.csv"})
RECORD = "t_s,eta_m\n0.0,0.0\n0.1,0.002\n0.2,0.001\n"

# Every declared key of every section: (section, key, metadata)
KEYS = [(sec, f.name, f.metadata) for sec, cls in _SECTIONS.items()
        for f in dataclasses.fields(cls)]
# Keys whose validity depends on other keys (a wrong type is still caught, a range is not
# a property of the key alone): left out of the out-of-range strategy.
RANGED = [(s, k, m) for s, k, m in KEYS if m["kind"] in ("float", "int")
          and (m["lo"] is not None or m["hi"] is not None)]

text = st.text(alphabet="abcxyz", min_size=1, max_size=6)
WRONG_TYPE = {
    "float": st.one_of(text, st.booleans(), st.lists(st.floats(0, 1), max_size=2)),
    "int": st.one_of(text, st.booleans(), st.floats(0.1, 0.9)),
    "bool": st.one_of(text, st.integers(0, 3), st.floats(0, 1)),
    "str": st.one_of(st.integers(0, 9), st.booleans(), st.lists(text, max_size=2)),
    "floats": st.one_of(text, st.booleans(), st.lists(text, min_size=1, max_size=3)),
    "points": st.one_of(st.floats(0, 1), text, st.lists(st.floats(0, 1), min_size=1,
                                                        max_size=3)),
    "center": st.one_of(st.floats(0, 1), st.booleans(), text.filter(
        lambda s: s not in ("bottom", "surface"))),
    "damping": st.one_of(text, st.booleans()),
    "strs": st.one_of(text, st.booleans(), st.lists(st.integers(0, 9), min_size=1,
                                                    max_size=2)),
}


def _toml(data: dict) -> str:
    lines = []
    for k, v in data.items():
        if not isinstance(v, dict):
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    for sec, table in data.items():
        if isinstance(table, dict):
            lines.append(f"[{sec}]")
            lines.extend(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in table.items())
    return "\n".join(lines) + "\n"


def _with(data: dict, section: str, key: str, value) -> dict:
    out = {s: (dict(t) if isinstance(t, dict) else t) for s, t in data.items()}
    out.setdefault(section, {})
    if section in ("surge", "heave", "pitch"):
        out[section].setdefault("amplitude_deg" if section == "pitch" else "amplitude", 1.0)
        if key not in ("period", "frequency", "frequency_ratio"):
            out[section].setdefault("frequency_ratio", 0.9)
    if section == "record":
        out[section].setdefault("file", "record.csv")
    if section == "modal":
        out["model"] = "linear"
    out[section][key] = value
    return out


@pytest.fixture
def no_compute(monkeypatch):
    """Building a simulation or solving the modal equations fails the test."""
    def reached(*args, **kwargs):
        raise AssertionError("bad input reached the compute")

    monkeypatch.setattr(driver, "make_simulation", reached)
    monkeypatch.setattr(modal, "run_modal", reached)


def _assert_rejected(tmp_path, capsys, data: dict, field: str, record: str = RECORD,
                     extra=()):
    (tmp_path / "record.csv").write_text(record)
    path = tmp_path / "scene.toml"
    path.write_text(_toml(data))
    try:
        code = cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet", *extra])
    except SystemExit as exc:      # argparse's exit on a bad command line
        code = exc.code
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    assert field in err, (field, err)


def test_the_base_scene_is_valid(tmp_path):
    (tmp_path / "record.csv").write_text(RECORD)
    assert scene_from_dict(BASE, source=str(tmp_path / "scene.toml")).surge is not None


@SETTINGS
@given(st.data())
def test_wrong_type_names_the_key(tmp_path, capsys, no_compute, data):
    sec, key, meta = data.draw(st.sampled_from(KEYS), label="key")
    value = data.draw(WRONG_TYPE[meta["kind"]], label="value")
    _assert_rejected(tmp_path, capsys, _with(BASE, sec, key, value), f"{sec}.{key}")


@SETTINGS
@given(st.data())
def test_out_of_range_names_the_key(tmp_path, capsys, no_compute, data):
    sec, key, meta = data.draw(st.sampled_from(RANGED), label="key")
    lo, hi = meta["lo"], meta["hi"]
    options = []
    if lo is not None:
        below = st.floats(lo - 1e3, lo, exclude_max=not meta["lo_open"])
        options.append(below.map(lambda v: math.floor(v) if meta["kind"] == "int" else v)
                       .filter(lambda v: v < lo or (meta["lo_open"] and v == lo)))
    if hi is not None:
        above = st.floats(hi, hi + 1e3, exclude_min=True)
        options.append(above.map(lambda v: math.ceil(v) if meta["kind"] == "int" else v)
                       .filter(lambda v: v > hi))
    value = data.draw(st.one_of(options), label="value")
    _assert_rejected(tmp_path, capsys, _with(BASE, sec, key, value), f"{sec}.{key}")


@SETTINGS
@given(sec=st.sampled_from(["tank", "fluid", "numerics", "run", "surge", "probes", ""]),
       key=st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=12))
def test_unknown_key_names_it(tmp_path, capsys, no_compute, sec, key):
    allowed = ([f.name for f in dataclasses.fields(_SECTIONS[sec])] if sec else
               ["name", "model", *_SECTIONS, "sweep"])
    if key in allowed:
        return
    if sec:
        scene = _with(BASE, sec, key, 1.0)
    else:
        scene = {**BASE, key: 1.0}
    _assert_rejected(tmp_path, capsys, scene, f"{sec}.{key}" if sec else key)


@SETTINGS
@given(st.sampled_from([("tank", "length"), ("tank", "height"), ("fluid", "depth"),
                        ("run", "duration"), ("numerics", "dx"), ("surge", "amplitude")]))
def test_missing_required_key_names_it(tmp_path, capsys, no_compute, where):
    sec, key = where
    scene = {s: (dict(t) if isinstance(t, dict) else t) for s, t in BASE.items()}
    del scene[sec][key]
    _assert_rejected(tmp_path, capsys, scene, f"{sec}.{key}")


@SETTINGS
@given(factor=st.floats(1.0, 5.0))
def test_fluid_deeper_than_the_tank(tmp_path, capsys, no_compute, factor):
    _assert_rejected(tmp_path, capsys, _with(BASE, "fluid", "depth", 0.6 * factor),
                     "fluid.depth")


@SETTINGS
@given(x=st.one_of(st.floats(-5.0, 0.0), st.floats(0.8, 5.0)), index=st.integers(0, 2))
def test_probe_outside_the_tank(tmp_path, capsys, no_compute, x, index):
    probes = [0.05, 0.4, 0.7]
    probes[index] = x
    _assert_rejected(tmp_path, capsys, _with(BASE, "probes", "x", probes),
                     f"probes.x[{index}]")


@SETTINGS
@given(point=st.one_of(
    st.tuples(st.floats(0.01, 0.79), st.floats(0.01, 0.59)),        # inside, off the walls
    st.tuples(st.floats(-3.0, -0.01), st.floats(0.0, 0.6)),         # beyond the left wall
    st.tuples(st.floats(0.0, 0.8), st.floats(0.61, 3.0)),           # above the tank
    st.tuples(st.floats(0.01, 0.79), st.just(0.6))))                # ceiling, but none
def test_sensor_outside_or_off_the_walls(tmp_path, capsys, no_compute, point):
    sensors = [[0.0, 0.1], list(point)]
    _assert_rejected(tmp_path, capsys, _with(BASE, "sensors", "positions", sensors),
                     "sensors.positions[1]")


@SETTINGS
@given(factor=st.floats(1.01, 100.0))
def test_unstable_time_step(tmp_path, capsys, no_compute, factor):
    limit = time_step_limit(scene_from_dict(BASE, source=str(tmp_path / "scene.toml")))
    _assert_rejected(tmp_path, capsys, _with(BASE, "numerics", "dt", limit * factor),
                     "numerics.dt")


@SETTINGS
@given(dx=st.floats(0.3 / 4 * 1.01, 3.0))
def test_dx_too_coarse_for_the_depth(tmp_path, capsys, no_compute, dx):
    _assert_rejected(tmp_path, capsys, _with(BASE, "numerics", "dx", dx), "numerics.dx")


@SETTINGS
@given(content=st.one_of(
    st.just(""),                                                     # empty
    st.just("t,eta\n0.0,0.0\n"),                                     # one row
    st.lists(st.sampled_from(["0.1,0.2,0.3", "0.1;x", "nan,1", "a b"]), min_size=1,
             max_size=3).map(lambda bad: "t,eta\n0,0\n" + "\n".join(bad) + "\n")))
def test_malformed_record(tmp_path, capsys, no_compute, content):
    _assert_rejected(tmp_path, capsys, BASE, "record.file", record=content)


@SETTINGS
@given(name=st.text(alphabet="abcxyz", min_size=1, max_size=8))
def test_missing_record(tmp_path, capsys, no_compute, name):
    _assert_rejected(tmp_path, capsys, _with(BASE, "record", "file", f"missing_{name}.csv"),
                     "record.file")


@SETTINGS
@given(args=st.one_of(
    st.tuples(st.just("--set"), st.sampled_from(["numerics.dx", "nodot", "tank.lenght=1"])),
    st.tuples(st.sampled_from(["--frobnicate", "--outt"]), st.just("x"))))
def test_bad_command_line(tmp_path, capsys, no_compute, args):
    field = {"numerics.dx": "--set numerics.dx", "nodot": "--set nodot",
             "tank.lenght=1": "tank.lenght"}.get(args[1], args[0])
    _assert_rejected(tmp_path, capsys, BASE, field, extra=args)
