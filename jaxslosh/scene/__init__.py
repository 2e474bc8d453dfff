"""Scenes: the TOML scene format, its validation, sweep expansion and TOML writing.

Every key, its type, default, unit and allowed range is declared once, in
:mod:`jaxslosh.scene.schema`; loading and validating a scene imports no JAX and starts no
backend, so ``jax.distributed.initialize()`` can still follow it.
"""

from jaxslosh.scene.schema import *  # noqa: F403
from jaxslosh.scene.schema import __all__  # noqa: F401
