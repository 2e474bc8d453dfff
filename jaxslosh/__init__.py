"""jaxslosh: differentiable, vectorised weakly-compressible SPH for sloshing in 2D tanks.

Importing jaxslosh enables 64-bit types in JAX (``jax_enable_x64``) so that scenes can choose
``numerics.dtype = "float64"``; float32 scenes still run in float32.

It also splits the CPU into one JAX device per core (``XLA_FLAGS=
--xla_force_host_platform_device_count=<cores>``, unless XLA_FLAGS already sets it or
``JAXSLOSH_HOST_DEVICES`` gives another count), so that a sweep runs one case per core in
parallel (measured with benchmarks/batch.py: 1.10x the throughput of sequential runs for 5
cases and 1.22x for 16 on 2 cores, where one run keeps 1.4 cores busy). Single runs use the
first device and are unaffected (2.04 vs 2.08 ms/step).
This must happen before JAX starts its backend: import jaxslosh before using jax.

``JAXSLOSH_CACHE_DIR=<folder>`` turns on a persistent compilation cache, so a scene compiles
once, not once per process (off by default; see below).

    >>> import jaxslosh
    >>> scene = jaxslosh.load_scene("configs/faltinsen_T1.3.toml", {"numerics.dx": 0.04})
    >>> results = jaxslosh.run(scene, out="runs/quick")
    >>> results.elevation.shape          # (T, P)
"""

import os as _os

_flags = _os.environ.get("XLA_FLAGS", "")
if "xla_force_host_platform_device_count" not in _flags:
    _count = _os.environ.get("JAXSLOSH_HOST_DEVICES") or str(_os.cpu_count() or 1)
    _os.environ["XLA_FLAGS"] = f"{_flags} --xla_force_host_platform_device_count={_count}".strip()

_cache = _os.environ.get("JAXSLOSH_CACHE_DIR")
if _cache:
    # XLA reads its C++ log level when jaxlib loads, so this precedes "import jax" (see below).
    _os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

import importlib as _importlib  # noqa: E402

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

# Persistent compilation cache, opt-in: JAXSLOSH_CACHE_DIR=<folder> keeps compiled programs
# across processes (measured: a 10 s run at dx = 0.02 took 53.3 s, then 46.1 s; a 1 s run at
# dx = 0.04 8.2 s, then 2.6 s). Off by default: jax 0.10 crashed (segfault) writing a program
# sharded over two CPU devices to it (the coupled-study sweep). Entries go to a subfolder per
# CPU model and feature set, so a shared folder never serves code built for another CPU. XLA's
# CPU loader logs a spurious multi-kilobyte "machine feature +prefer-no-gather is not
# supported" error at every cache hit (openxla/xla#44565: it checks LLVM tuning flags as ISA
# features); with the cache on and TF_CPP_MIN_LOG_LEVEL unset, XLA's C++ log is therefore
# limited to fatal messages (Python errors are unaffected).
if _cache and not jax.config.jax_compilation_cache_dir:
    import hashlib as _hashlib
    import platform as _platform

    _cpu = _platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as _f:
            _cpu = "".join(ln for ln in _f if ln.startswith(("model name", "flags")))
    except OSError:
        pass
    _tag = f"{_platform.machine()}-{_hashlib.sha1(_cpu.encode()).hexdigest()[:12]}"
    jax.config.update("jax_compilation_cache_dir", _os.path.join(_cache, _tag))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)

__version__ = "0.2.0"

# The public API, imported on first use: importing jaxslosh must not start JAX's backend
# (jax-md builds arrays at import), so that jax.distributed.initialize() can still be called
# after it (``jaxslosh sweep --distributed``).
_API = {
    "Scene": "scene", "SceneError": "scene", "load_scene": "scene", "scene_from_dict": "scene",
    "scene_from_toml": "scene",
    "SimulationError": "driver", "run": "driver", "resume": "driver",
    "make_simulation": "driver", "load_checkpoint": "checkpoint",
    "Results": "io", "SweepResults": "io", "load_results": "io",
    "SweepError": "batch", "sweep": "batch",
    "calibrate": "calibration", "CalibrationError": "calibration",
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
