"""Shared fixtures; the small test scenes live in helpers.py.

Importing jaxslosh leaves JAX's 64-bit setting alone; its public calls (run, sweep, calibrate,
the modal tier) scope float64 themselves. Many tests call the lower-level pieces (systems,
forces, kernels) on float64 scenes directly, so every test runs inside
:func:`jaxslosh.runtime.float64`, except those marked ``no_float64_scope``."""

import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(__file__))


@pytest.fixture(autouse=True)
def _float64_scope(request):
    if request.node.get_closest_marker("no_float64_scope"):
        yield
        return
    from jaxslosh.runtime import float64

    with float64():
        yield
