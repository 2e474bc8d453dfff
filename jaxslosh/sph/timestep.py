"""The time step of a scene, without building anything: the stability limits that scene
validation checks a fixed ``numerics.dt`` against, and the dt a run uses (light: no particle
or neighbour-list code and no JAX backend, so bad input is rejected fast).

The kick-drift-kick step of :mod:`jaxslosh.sph.integrate` ran stably up to CFL 0.5 (measured on
the Faltinsen scene), so dt is bounded by 0.5 h / (c0 + U) and by the force condition
0.5 sqrt(h / a_max), a_max the largest frame acceleration over the run; ``numerics.cfl``
(default 0.35) sets the margin below that edge. Both bounds are known before the run: the
particle speed is estimated by the scene's speed scale U = max(sqrt(g d), sqrt(2 g s))
(:attr:`jaxslosh.scene.Scene.speed_scale`, s the walls' stroke) and the acceleration by the
frame's. A run checks the flow it actually meets against the same edge at every output: the
effective CFL number dt (c0 + max |v|) / h and the force number dt sqrt(max |a| / h) stop it
above 0.5 (:mod:`jaxslosh.engine.health`), as does max |v| > 0.5 c0 (weak compressibility).
With the laminar viscosity on, dt is also bounded by the viscous diffusion condition
dt <= 0.125 h^2 / nu (Morris, Fox & Zhu 1997), counted in the same limits.
"""

from __future__ import annotations

import math

from jaxslosh.motion import make_motion, max_frame_acceleration
from jaxslosh.scene import Scene

__all__ = ["STABLE_CFL", "time_step_limit", "default_time_step"]

STABLE_CFL = 0.5  # a fixed dt above 0.5 h / (c0 + v) is rejected as unstable


def _reference_speed(scene: Scene) -> float:
    """The particle speed dt is set against (m/s): the scene's flow speed scale U."""
    return scene.speed_scale


def _max_acceleration(scene: Scene) -> float:
    motion = make_motion(scene)
    extent = math.hypot(scene.tank.length, scene.tank.height)
    return max_frame_acceleration(motion, scene.run.duration, extent)


def _viscous_limit(scene: Scene) -> float:
    """0.125 h^2 / nu (s) with the laminar viscosity on, else inf."""
    nu = scene.fluid.viscosity
    if not scene.numerics.laminar_viscosity or nu <= 0:
        return math.inf
    return 0.125 * scene.smoothing_length**2 / nu


def time_step_limit(scene: Scene) -> float:
    """The largest stable fixed dt (s): CFL 0.5 h / (c0 + U), 0.5 sqrt(h / a_max) and,
    with the laminar viscosity, 0.125 h^2 / nu."""
    h, c0 = scene.smoothing_length, scene.sound_speed
    cfl = STABLE_CFL * h / (c0 + _reference_speed(scene))
    force = STABLE_CFL * math.sqrt(h / _max_acceleration(scene))
    return min(cfl, force, _viscous_limit(scene))


def default_time_step(scene: Scene) -> float:
    """dt (s) from numerics.cfl (or numerics.dt), fitted to a whole number of steps per output
    interval."""
    if scene.numerics.dt is not None:
        dt = scene.numerics.dt
    else:
        h, c0, cfl = scene.smoothing_length, scene.sound_speed, scene.numerics.cfl
        dt = min(cfl * h / (c0 + _reference_speed(scene)),
                 cfl * math.sqrt(h / _max_acceleration(scene)), _viscous_limit(scene))
    n = math.ceil(scene.run.output_interval / dt - 1e-9)
    return scene.run.output_interval / n
