"""Small scenes for fast tests (imported by the test modules as ``helpers``).

Each test states the resolution it uses and why it suffices.
"""

from __future__ import annotations

import copy

import jaxslosh  # noqa: F401
from jaxslosh.scene import scene_from_dict

BASE = {
    "name": "test",
    "model": "sph",
    "tank": {"length": 0.8, "height": 0.6, "ceiling": False},
    "fluid": {"depth": 0.3},
    "numerics": {"dx": 0.025, "dtype": "float64"},
    "probes": {"x": [0.05]},
    "run": {"duration": 0.2, "output_interval": 0.02},
}


def make_scene_dict(**sections) -> dict:
    """BASE with sections updated key by key; a value of None removes a section."""
    data = copy.deepcopy(BASE)
    for sec, table in sections.items():
        if table is None:
            data.pop(sec, None)
        elif isinstance(table, dict):
            data.setdefault(sec, {}).update(table)
        else:
            data[sec] = table
    return data


def make_scene(**sections):
    return scene_from_dict(make_scene_dict(**sections))
