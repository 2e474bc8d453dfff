"""jaxslosh: differentiable, vectorised weakly-compressible SPH for sloshing in 2D tanks.

Importing jaxslosh changes no JAX setting and starts no JAX backend (so
``jax.distributed.initialize()`` can still follow it): 64-bit types are scoped to jaxslosh's
own calls, and splitting the CPU into one device per core for sweeps is explicit
(:func:`use_host_devices`, done by ``jaxslosh sweep``); see :mod:`jaxslosh.runtime`.
``JAXSLOSH_CACHE_DIR=<folder>`` turns on a persistent compilation cache.

    >>> import jaxslosh
    >>> scene = jaxslosh.load_scene("configs/faltinsen_T1.3.toml", {"numerics.dx": 0.04})
    >>> results = jaxslosh.run(scene, out="runs/quick")
    >>> results.elevation.shape          # (T, P)

Where things are: :mod:`jaxslosh.scene` (the scene format), :mod:`jaxslosh.sph` (the SPH
method), :mod:`jaxslosh.modal` (the modal tier), :mod:`jaxslosh.motion` (tank motion),
:mod:`jaxslosh.engine` (the one loop that advances a batch of cases, forward or
differentiated), :mod:`jaxslosh.studies` (runs, sweeps, calibration, charts),
:mod:`jaxslosh.output` (results.h5, XDMF, plots, records), :mod:`jaxslosh.cli`.
"""

import importlib as _importlib
import os as _os

if _os.environ.get("JAXSLOSH_CACHE_DIR"):
    # XLA reads its C++ log level when jaxlib loads (see runtime.enable_compilation_cache).
    _os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")
    from jaxslosh.runtime import enable_compilation_cache as _enable_cache

    _enable_cache(_os.environ["JAXSLOSH_CACHE_DIR"])

__version__ = "0.2.0"

# The public API, imported on first use (importing jaxslosh stays light).
_API = {
    "Scene": "scene", "SceneError": "scene", "load_scene": "scene", "scene_from_dict": "scene",
    "scene_from_toml": "scene",
    "SimulationError": "engine.health", "run": "studies.run", "resume": "studies.run",
    "make_simulation": "studies.run", "load_checkpoint": "engine.checkpoint",
    "Results": "output.results", "SweepResults": "output.results",
    "load_results": "output.results",
    "SweepError": "studies.sweep", "sweep": "studies.sweep",
    "calibrate": "studies.calibration", "CalibrationError": "studies.calibration",
    "use_host_devices": "runtime", "JaxsloshError": "errors", "RecordError": "output.records",
    "ensemble_statistics": "studies.statistics", "make_motion": "motion",
    "MotionRecordError": "motion",
}
__all__ = [*_API, "__version__"]


def __getattr__(name: str):
    if name in _API:
        value = getattr(_importlib.import_module(f"jaxslosh.{_API[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'jaxslosh' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_API))
