"""jaxslosh: differentiable, vectorised weakly-compressible SPH for sloshing in 2D tanks.

Importing jaxslosh enables 64-bit types in JAX (``jax_enable_x64``) so that scenes can choose
``numerics.dtype = "float64"``; float32 scenes still run in float32.

    >>> import jaxslosh
    >>> scene = jaxslosh.load_scene("configs/faltinsen_T1.3.toml", {"numerics.dx": 0.04})
    >>> results = jaxslosh.run(scene, out="runs/quick")
    >>> results.elevation.shape          # (T, P)
"""

import jax

jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"

from jaxslosh.driver import SimulationError, make_simulation, run  # noqa: E402
from jaxslosh.io import Results, load_results  # noqa: E402
from jaxslosh.scene import Scene, SceneError, load_scene, scene_from_dict  # noqa: E402

__all__ = ["Scene", "SceneError", "SimulationError", "Results", "load_scene",
           "scene_from_dict", "run", "make_simulation", "load_results", "__version__"]
