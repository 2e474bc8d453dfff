"""Process-wide JAX settings, each explicit and documented: importing jaxslosh changes none of
the user's JAX configuration.

- :func:`float64` scopes 64-bit types (``jax.enable_x64``) to jaxslosh's own computations:
  the modal tier (diffrax) and the calibration's optimiser work in float64, and a scene may
  choose ``numerics.dtype = "float64"``; float32 scenes still run in float32. Outside those
  calls ``jax.config.jax_enable_x64`` keeps the user's value.
- :func:`use_host_devices` splits the CPU into one JAX device per core the process may use
  (``os.sched_getaffinity``), so that a sweep runs one case per core in parallel
  (``benchmarks/batch.py``). It must be called before JAX starts its backend. The
  ``jaxslosh sweep`` command does it by default (``--host-devices``); from Python it is
  opt-in.
- ``JAXSLOSH_CACHE_DIR=<folder>`` turns on a persistent compilation cache (read when
  jaxslosh is imported; :func:`enable_compilation_cache`).
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform

__all__ = ["float64", "with_float64", "use_host_devices", "usable_cores",
           "enable_compilation_cache"]


def float64():
    """Context manager: 64-bit JAX types inside, the user's setting restored after."""
    import jax

    return jax.enable_x64(True)


def with_float64(fn):
    """Decorator: run ``fn`` inside :func:`float64`."""

    @functools.wraps(fn)
    def wrapped(*args, **kwargs):
        with float64():
            return fn(*args, **kwargs)

    return wrapped


def usable_cores() -> int:
    """CPU cores this process may run on (its affinity mask; a container or ``taskset`` may
    allow fewer than ``os.cpu_count()``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _backend_started() -> bool:
    try:
        from jax._src import xla_bridge
    except ImportError:   # pragma: no cover - layout of another jax version
        return False
    check = getattr(xla_bridge, "backends_are_initialized", None)
    return bool(check()) if check is not None else False


def use_host_devices(count: int | None = None) -> int:
    """Split the CPU into ``count`` JAX devices (default: :func:`usable_cores`) by setting
    ``XLA_FLAGS=--xla_force_host_platform_device_count``. Returns the count set.

    Must precede the first JAX computation (JAX reads the flag when it starts its backend);
    raises RuntimeError otherwise. Leaves an XLA_FLAGS that already sets the count alone.
    Accelerators are unaffected: the flag concerns the CPU platform only.
    """
    count = usable_cores() if count is None else int(count)
    if count < 1:
        raise ValueError(f"use_host_devices: count must be >= 1 (got {count})")
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" in flags:
        return int(flags.split("xla_force_host_platform_device_count=")[1].split()[0])
    if _backend_started():
        raise RuntimeError("use_host_devices: JAX has already started its backend; call it "
                           "before the first JAX computation (or set XLA_FLAGS="
                           f"--xla_force_host_platform_device_count={count} before starting "
                           "Python)")
    os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={count}".strip()
    return count


def enable_compilation_cache(folder: str) -> str:
    """Persistent compilation cache in a subfolder of ``folder`` per CPU model and feature set
    (a shared folder never serves code built for another CPU); returns that subfolder.

    It holds the step too: the default ``cells`` builder is an XLA custom call
    (:func:`jaxslosh.sph.neighbors.ffi_neighbor_list`, since 2026-12-24), which JAX can
    serialise, where the ``jax.pure_callback`` it replaced kept every program that called it
    out of the cache (jax 0.10, ``jax/_src/compiler.py``: "callbacks" are not serialisable).
    Measured 2026-12-24 on the CI's smoke run (Faltinsen scene, dx = 0.06, 0.5 s, a fresh
    process each): 10.1 s without the cache, 11.3 s writing it, 7.1 s reading it. Off by
    default: jax 0.10 crashed (segfault) writing a program sharded over two CPU devices to it
    once (not reproduced on 2026-12-21: the two-device sweep test passed twice with the cache
    on). XLA's CPU loader
    logs a spurious "machine feature +prefer-no-gather is not supported" error at every cache hit
    (openxla/xla#44565), so with the cache on and TF_CPP_MIN_LOG_LEVEL unset XLA's C++ log is
    limited to fatal messages (set before jaxlib loads: :mod:`jaxslosh` does it at import).
    """
    import jax

    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as f:
            cpu = "".join(ln for ln in f if ln.startswith(("model name", "flags")))
    except OSError:
        pass
    tag = f"{platform.machine()}-{hashlib.sha1(cpu.encode()).hexdigest()[:12]}"
    path = os.path.join(folder, tag)
    if not jax.config.jax_compilation_cache_dir:
        jax.config.update("jax_compilation_cache_dir", path)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return path
