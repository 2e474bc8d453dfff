"""Linear modal theory of sloshing (PHYSICS_NOTES s.2), integrated with diffrax, and its
second-order mode-2 correction. Output has the same results.h5 layout as SPH.

Tank frame with x' = x - l/2 from the centre line, z' = z - d from the still surface (m).
Odd modes n = 1, 3, ..., 2N - 1 (eq. 11 for omega_n):

    k_n = n pi / l,   omega_n^2 = g k_n tanh(k_n d)
    zeta(x', t) = sum_n zeta_n(t) sin(k_n x')
    zeta_n'' + 2 xi_n omega_n zeta_n' + omega_n^2 (1 + z_s'' / g) zeta_n
        = -P_n [x_s'' + (g + z_s'') theta + (z_r + S_n) theta'']
    P_n = 4 (-1)^((n-1)/2) tanh(k_n d) / (l k_n),   S_n = (2 / k_n) tanh(k_n d / 2)
    zeta_n(0) = -a (-1)^((n-1)/2) for the [initial] surface d + a cos(n pi x / l) of odd n,
        else 0;   zeta_n'(0+) = -P_n [x_s'(0+) + (z_r + S_n) theta'(0+)]   (impulsive start)

Heave z_s(t) enters as the time-varying gravity g + z_s'' of the tank frame: the surface
condition phi_t + (g + z_s'') zeta = 0 with zeta_t = phi_z gives the stiffness term. Under
z_s = A_h cos(Omega t) it is Mathieu's equation zeta'' + omega_n^2 (1 - eps cos Omega t) zeta
= 0, eps = A_h Omega^2 / g, unstable near Omega = 2 omega_n with growth rate eps omega_n / 4
(docs/motion.md).

z_r is the height of the rotation centre above the still surface (z_r = -d: bottom centre).
The horizontal offset of the centre from x' = 0 only adds a uniform vertical acceleration,
which moves no odd mode at first order; it enters the pressure. x_s(t) and theta(t) are the
*same* functions the SPH solver uses (:mod:`jaxslosh.motion`: start, phase, ramp), with their
derivatives by autodiff. xi_n (damping ratio) is a traced parameter: gradients flow through
the diffrax solve.

Second order (model = "second_order", surge nonlinearity of Faltinsen et al. 2000), with
beta_1 = -zeta_1, f_2(x') = -cos(2 pi x' / l), T_i = tanh(i pi d / l), kappa = pi / l:

    beta_2'' + omega_2^2 beta_2 + d4 beta_1 beta_1'' + d5 beta_1'^2 = 0
    d4 = kappa (T_2 - 1/T_1),   d5 = -kappa [1/T_1 + T_2 (1 - T_1^2) / (2 T_1^2)]
    zeta = linear + beta_2 f_2(x')

(mode 2 takes the damping ratio of mode 1; the pitch forcing enters mode 2 only through
beta_1, its own quadratic terms are left out).

Wall pressure at a tank-fixed point (gauge, Pa), linear, with Phi = x_s' x' + theta' Psi +
sum phi_n sin(k_n x') cosh k_n(z' + d) / cosh k_n d the inertial potential:

    p = -rho g (z' + theta x')
        - rho [x_s'' x' + theta'' Psi + sum phi_n' sin(k_n x') cosh k_n(z' + d) / cosh k_n d]
    phi_n' = -g zeta_n - c_n (x_s'' + g theta),   c_n = 4 (-1)^((n-1)/2) / (l k_n^2)

Psi is the potential of a unit rotation of the tank about its centre (Laplace, dPsi/dn =
(e_theta x r) . n on the walls, Psi = 0 on the still surface), solved once on a lattice.
Points above the linear free surface read 0 Pa. Linear theory is unbounded at resonance and
has no roof: see :func:`choose_model` for when it is adequate.
"""

from __future__ import annotations

import math
import time as wallclock
from dataclasses import dataclass
from pathlib import Path

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

from jaxslosh.motion import Motion, make_motion
from jaxslosh.runtime import with_float64
from jaxslosh.scene import Scene, SceneError
from jaxslosh.sph.viscosity import boundary_layer_damping_ratio, boundary_layer_geometry

__all__ = ["ModalBasis", "modal_basis", "ModalSolution", "solve_modal", "probe_elevation",
           "centre_of_mass",
           "wall_elevation", "sensor_pressure", "closed_form_surge", "damping_ratios",
           "run_modal", "choose_model", "output_times", "LINEAR_STEEPNESS",
           "SECOND_ORDER_STEEPNESS", "HEADROOM_FRACTION"]


@dataclass(frozen=True)
class ModalBasis:
    """Static modal coefficients of a tank (numpy, SI units)."""

    length: float
    depth: float
    gravity: float
    n: np.ndarray       # (N,) odd mode numbers
    k: np.ndarray       # (N,) 1/m
    omega: np.ndarray   # (N,) rad/s
    P: np.ndarray       # (N,) dimensionless forcing coefficients
    S: np.ndarray       # (N,) m
    c: np.ndarray       # (N,) m, Fourier coefficients of x' in sin(k_n x')
    omega2: float       # rad/s, mode 2
    d4: float           # 1/m
    d5: float           # 1/m


def modal_basis(length: float, depth: float, gravity: float, modes: int) -> ModalBasis:
    """Coefficients of the first ``modes`` odd modes (PHYSICS_NOTES s.2)."""
    n = 2 * np.arange(modes) + 1
    k = n * math.pi / length
    th = np.tanh(k * depth)
    sign = (-1.0) ** ((n - 1) // 2)
    t1 = math.tanh(math.pi * depth / length)
    t2 = math.tanh(2 * math.pi * depth / length)
    kappa = math.pi / length
    return ModalBasis(
        length=length, depth=depth, gravity=gravity, n=n, k=k,
        omega=np.sqrt(gravity * k * th), P=4 * sign * th / (length * k),
        S=(2 / k) * np.tanh(k * depth / 2), c=4 * sign / (length * k**2),
        omega2=math.sqrt(gravity * 2 * kappa * t2), d4=kappa * (t2 - 1 / t1),
        d5=-kappa * (1 / t1 + t2 * (1 - t1**2) / (2 * t1**2)))


def _scene_basis(scene: Scene) -> ModalBasis:
    """The modal basis of a scene's tank with its [modal] mode count."""
    return modal_basis(scene.tank.length, scene.fluid.depth, scene.fluid.gravity,
                       scene.modal_settings.modes)


def output_times(scene: Scene) -> np.ndarray:
    """The output times (s) of a run: 0 to duration every output_interval."""
    n_out = int(round(scene.run.duration / scene.run.output_interval))
    return np.arange(n_out + 1) * scene.run.output_interval


def damping_ratios(scene: Scene) -> np.ndarray:
    """xi_n (N,) of the odd modes n = 1, 3, ...: the scene's [modal] damping (one value for all
    modes, or a list), plus, with a [damping] table, each mode's boundary-layer ratio
    sqrt(nu / (2 omega_n)) (G_n + 1/b) of PHYSICS_NOTES s.3 (jaxslosh.sph.viscosity)."""
    m = scene.modal_settings
    xi = np.broadcast_to(np.asarray(m.damping, float), (m.modes,)).copy()
    if scene.damping is not None:
        for i in range(m.modes):
            omega, geometry = boundary_layer_geometry(2 * i + 1, scene.tank.length,
                                                      scene.fluid.depth, scene.fluid.gravity)
            xi[i] += float(boundary_layer_damping_ratio(scene.fluid.viscosity, omega, geometry,
                                                        scene.damping.breadth))
    return xi


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class ModalSolution:
    """Modal amplitudes at the output times: zeta_n (T, N) in m, their rates (T, N) in m/s,
    and the second-order mode-2 amplitude beta_2 (T,) in m (zeros for the linear model)."""

    time: jax.Array
    zeta: jax.Array
    zeta_rate: jax.Array
    beta2: jax.Array
    beta2_rate: jax.Array


def initial_amplitudes(scene: Scene) -> np.ndarray:
    """zeta_n(0) (N,) in m of the [initial] surface z = d + a cos(m pi x / l) (m odd):
    cos(m pi x / l) = -(-1)^((m-1)/2) sin(k_m x'), so zeta_m(0) = -a (-1)^((m-1)/2). An even
    mode is not in the odd basis: a SceneError."""
    modes = scene.modal_settings.modes
    out = np.zeros(modes)
    init = scene.initial
    if init is None or init.surface_amplitude == 0.0:
        return out
    m = init.surface_mode
    if m % 2 == 0 or (m + 1) // 2 > modes:
        raise SceneError(f"initial.surface_mode: the modal tier has the odd modes "
                         f"1..{2 * modes - 1} (got {m}); use model = \"sph\", or an odd mode "
                         "within modal.modes")
    out[(m - 1) // 2] = -init.surface_amplitude * (-1.0) ** ((m - 1) // 2)
    return out


def _rotation_height(scene: Scene) -> float:
    """z_r (m): height of the rotation centre above the still surface."""
    return scene.pitch_center[1] - scene.fluid.depth


@with_float64
def solve_modal(scene: Scene, times, damping=None, second_order: bool = False,
                motion: Motion | None = None, rtol: float = 1e-10, atol: float = 1e-12
                ) -> ModalSolution:
    """Integrate the modal ODEs with diffrax (Dopri8, adaptive) and sample at ``times`` (s).

    ``damping`` (N,) are the damping ratios xi_n (default: the scene's); pass a traced array
    to differentiate with respect to them.
    """
    basis = _scene_basis(scene)
    motion = make_motion(scene) if motion is None else motion
    t_last = float(np.asarray(times)[-1])   # static (sizes the step budget), also under jit
    times = jnp.asarray(times, jnp.float64)
    xi = jnp.asarray(damping_ratios(scene) if damping is None else damping, jnp.float64)
    omega = jnp.asarray(basis.omega)
    P, S = jnp.asarray(basis.P), jnp.asarray(basis.S)
    z_r = _rotation_height(scene)
    g = scene.fluid.gravity

    def forcing(t):
        """(-P_n [x_s'' + g_eff theta + (z_r + S_n) theta''], g_eff / g) at t."""
        _, _, xsdd = motion.surge_kinematics(t)
        _, _, zsdd = motion.heave_kinematics(t)
        theta, _, thdd = motion.pitch_kinematics(t)
        return -P * (xsdd + (g + zsdd) * theta + (z_r + S) * thdd), 1.0 + zsdd / g

    def rhs(t, y, xi):
        zeta, rate, b2, b2_rate = y
        force, gravity_factor = forcing(t)
        acc = force - 2 * xi * omega * rate - omega**2 * gravity_factor * zeta
        if second_order:
            beta1, beta1_rate, beta1_acc = -zeta[0], -rate[0], -acc[0]
            b2_acc = (-basis.omega2**2 * gravity_factor * b2
                      - 2 * xi[0] * basis.omega2 * b2_rate
                      - basis.d4 * beta1 * beta1_acc - basis.d5 * beta1_rate**2)
        else:
            b2_acc = jnp.zeros_like(b2)
        return rate, acc, b2_rate, b2_acc

    t0 = jnp.asarray(0.0, jnp.float64)
    _, xsd0, _ = motion.surge_kinematics(t0)
    _, thd0, _ = motion.pitch_kinematics(t0)
    rate0 = -P * (xsd0 + (z_r + S) * thd0)
    zero = jnp.zeros((), jnp.float64)
    y0 = (jnp.asarray(initial_amplitudes(scene)), rate0, zero, zero)
    jumps = [r for r in motion.jump_times if 0 < r < t_last]
    controller = diffrax.PIDController(rtol=rtol, atol=atol)
    if jumps:
        controller = diffrax.ClipStepSizeController(controller, jump_ts=jnp.asarray(jumps))
    t1 = times[-1]
    # A record's interpolant has a kink in its acceleration at every sample: steps shrink
    # there, so the step budget counts the samples the run crosses.
    knots = sum(int(np.asarray(getattr(q, "knots", ())).size)
                for q in (motion.surge, motion.heave, motion.pitch))
    n_steps = int(200 * t_last * basis.omega[-1] / (2 * math.pi)) + 10000 + 8 * knots
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rhs), diffrax.Dopri8(), t0=t0, t1=t1, dt0=1e-3, y0=y0, args=xi,
        saveat=diffrax.SaveAt(ts=times), stepsize_controller=controller, max_steps=n_steps)
    zeta, rate, b2, b2_rate = sol.ys
    return ModalSolution(time=times, zeta=zeta, zeta_rate=rate, beta2=b2, beta2_rate=b2_rate)


def _elevation_at(basis: ModalBasis, sol: ModalSolution, x):
    """zeta (T, X) at tank positions x (X,) m from the left wall."""
    xp = jnp.asarray(x, jnp.float64) - basis.length / 2
    linear = sol.zeta @ jnp.sin(jnp.asarray(basis.k)[:, None] * xp[None, :])
    second = sol.beta2[:, None] * (-jnp.cos(2 * math.pi * xp / basis.length))[None, :]
    return linear + second


@with_float64
def probe_elevation(scene: Scene, sol: ModalSolution):
    """Elevation (T, P) in m at the scene's probes."""
    basis = _scene_basis(scene)
    return _elevation_at(basis, sol, np.asarray(scene.probes.x, float))


@with_float64
def wall_elevation(scene: Scene, sol: ModalSolution):
    """Elevation (T, 2) in m at the left and right walls (the linear crest)."""
    basis = _scene_basis(scene)
    return _elevation_at(basis, sol, np.array([0.0, scene.tank.length]))


@with_float64
def centre_of_mass(scene: Scene, sol: ModalSolution):
    """The liquid's centre of mass (T, 2) in m, tank frame from the inner lower left corner,
    of the modal surface (the incompressible liquid under zeta(x', t); the SPH series
    :func:`jaxslosh.sph.probes.centre_of_mass` measures the same thing). With
    int_{-l/2}^{l/2} x' sin(k_n x') dx' = 2 (-1)^((n-1)/2) / k_n^2 for odd n, the even
    mode 2 giving nothing, and the modes orthogonal over the tank:

        x_c = l / 2 + (2 / (l d)) sum_n (-1)^((n-1)/2) zeta_n / k_n^2
            = l / 2 + sum_n c_n zeta_n / (2 d)        (c_n of the module docstring)
        z_c = d / 2 + (sum_n zeta_n^2 + beta_2^2) / (4 d)
    """
    basis = _scene_basis(scene)
    depth = scene.fluid.depth
    x = basis.length / 2 + (sol.zeta @ jnp.asarray(basis.c)) / (2.0 * depth)
    z = depth / 2 + (jnp.sum(sol.zeta**2, axis=-1) + sol.beta2**2) / (4.0 * depth)
    return jnp.stack([x, z], axis=-1)


@with_float64
def closed_form_surge(basis: ModalBasis, amplitude: float, sigma: float, t, start: str):
    """Closed-form zeta_n(t) (T, N) for undamped surge without ramp (PHYSICS_NOTES s.2).

    sine: x_s = A sin(sigma t):  zeta_n = P_n A sigma (sigma sin sigma t - omega_n sin omega_n t)
                                          / (omega_n^2 - sigma^2)
    rest: x_s = A (cos sigma t - 1): zeta_n = P_n A sigma^2 (cos sigma t - cos omega_n t)
                                          / (omega_n^2 - sigma^2)
    """
    t = np.asarray(t)[:, None]
    w, P = basis.omega[None, :], basis.P[None, :]
    if start == "sine":
        return P * amplitude * sigma * (sigma * np.sin(sigma * t) - w * np.sin(w * t)) / (
            w**2 - sigma**2)
    return P * amplitude * sigma**2 * (np.cos(sigma * t) - np.cos(w * t)) / (w**2 - sigma**2)


def _rotation_potential(scene: Scene):
    """Psi(x, z) for a unit pitch rate about the scene's centre (tank coordinates, m^2/s),
    Psi = 0 on the still surface; from the lattice Laplace solve, interpolated linearly."""
    from scipy.interpolate import RegularGridInterpolator

    from jaxslosh.sph.potential import solve_wall_potential

    l, d = scene.tank.length, scene.fluid.depth
    nx = 120
    nz = max(8, int(round(nx * d / l)))
    sx, sz = l / nx, d / nz
    ii, kk = np.meshgrid(np.arange(nx), np.arange(nz), indexing="ij")
    cells = np.stack([ii.ravel(), kk.ravel()], axis=-1)
    cx, cz = scene.pitch_center
    phi, _ = solve_wall_potential(cells, (sx, sz), nx,
                                  lambda x, z: (-(z - cz), x - cx))
    grid = phi.reshape(nx, nz)
    return RegularGridInterpolator(((np.arange(nx) + 0.5) * sx, (np.arange(nz) + 0.5) * sz),
                                   grid, bounds_error=False, fill_value=None)


@with_float64
def sensor_pressure(scene: Scene, sol: ModalSolution, motion: Motion | None = None):
    """Linear pressure (T, S) in Pa at the scene's sensors (0 where above the free surface)."""
    points = np.asarray(scene.sensors.positions, float).reshape(-1, 2)
    t = sol.time
    if len(points) == 0:
        return jnp.zeros((t.shape[0], 0))
    motion = make_motion(scene) if motion is None else motion
    basis = _scene_basis(scene)
    rho, g, d, l = scene.fluid.density, scene.fluid.gravity, scene.fluid.depth, scene.tank.length
    _, _, xsdd = jax.vmap(motion.surge_kinematics)(t)
    _, _, zsdd = jax.vmap(motion.heave_kinematics)(t)
    theta, _, thdd = jax.vmap(motion.pitch_kinematics)(t)
    g = g + zsdd              # (T,) the tank frame's gravity under heave
    xp, zp = points[:, 0] - l / 2, points[:, 1] - d
    c = jnp.asarray(basis.c)
    depth_factor = np.cosh(np.outer(np.minimum(zp, 0.0) + d, basis.k)) / np.cosh(basis.k * d)
    shape = jnp.asarray(np.sin(np.outer(xp, basis.k)) * depth_factor)          # (S, N)
    phi_rate = -g[:, None] * sol.zeta - c[None, :] * (xsdd + g * theta)[:, None]  # (T, N)
    p = (-rho * g[:, None] * (zp[None, :] + theta[:, None] * xp[None, :])
         - rho * (xsdd[:, None] * xp[None, :] + phi_rate @ shape.T))
    if motion.pitch is not None:
        psi = _rotation_potential(scene)(np.stack([points[:, 0], np.minimum(points[:, 1], d)],
                                                  -1))
        p = p - rho * thdd[:, None] * jnp.asarray(psi)[None, :]
    # Dry above the linear free surface at the sensor's x.
    surface = _elevation_at(basis, sol, points[:, 0])
    return jnp.where(zp[None, :] > surface, 0.0, p)


@with_float64
def run_modal(scene: Scene, out: str | Path | None = None, progress: bool = True,
              plot: bool = True, choice: dict | None = None):
    """Run the linear or second-order model of a scene; writes ``out/results.h5`` (the SPH
    layout, without particle data) and the plot. Returns the
    :class:`~jaxslosh.output.results.Results`."""
    from jaxslosh import __version__
    from jaxslosh.output.results import ResultsWriter, load_results
    from jaxslosh.scene import scene_to_toml

    model = scene.model if choice is None else choice["model"]
    out = Path(out) if out is not None else Path("runs") / scene.name
    t_start = wallclock.perf_counter()
    times = output_times(scene)
    n_out = len(times) - 1
    motion = make_motion(scene)
    sol = solve_modal(scene, times, second_order=(model == "second_order"), motion=motion)
    elevation = np.asarray(probe_elevation(scene, sol))
    pressure = np.asarray(sensor_pressure(scene, sol, motion))
    wall = wallclock.perf_counter() - t_start
    attrs = dict(config_toml=scene_to_toml(scene), jaxslosh_version=__version__, model=model,
                 name=scene.name, omega1=scene.omega1, n_modes=scene.modal_settings.modes,
                 scene_source=scene.source or "", wall_time_s=wall)
    if choice is not None:
        attrs.update(model_requested="auto", model_reason=choice["reason"])
    series = {"probes/elevation": elevation, "sensors/pressure": pressure,
              "fluid/centre_of_mass": np.asarray(centre_of_mass(scene, sol))}
    writer = ResultsWriter(out / "results.h5", attrs, scene.probes.x,
                           np.asarray(scene.sensors.positions).reshape(-1, 2), np.zeros((0, 2)),
                           series={k: v.shape[1:] for k, v in series.items()})
    writer.append(times, series)
    writer.close("completed")
    if progress:
        print(f"{scene.name}: {model} modal theory, {scene.modal_settings.modes} odd modes, "
              f"{n_out} outputs in {wall:.2f} s")
    if plot:
        from jaxslosh.output.plot import plot_results

        plot_results(out)
    return load_results(out)


# --------------------------------------------------------------------------------------------
# model = "auto"
# --------------------------------------------------------------------------------------------

# Thresholds measured by the validity grid (benchmarks/validity.py: 4 amplitudes x 6 frequency
# ratios, SPH at dx = 0.04 as the reference, README "Which model when"): linear theory kept
# its crest within 10 % of SPH at every resolved point with steepness k1 c <= 0.171 and missed
# from 0.234 on; second order stayed within 10 % from 0.117 up to 0.551 and missed at 0.703
# (below ~0.1 and off resonance it is worse than linear). A crest that reaches 80 % of the
# headroom means ceiling impacts or spill, which neither modal model has.
LINEAR_STEEPNESS = 0.2
SECOND_ORDER_STEEPNESS = 0.55
HEADROOM_FRACTION = 0.8


@with_float64
def choose_model(scene: Scene) -> dict:
    """Pick the cheapest adequate model from the modal solutions, before any SPH runs.

    c is the largest |zeta| at the walls over the whole run in linear theory (closeness to
    resonance and the beat build-up over the run length are in it: at resonance it grows
    without bound); the crest for the headroom test is the highest wall crest of the
    second-order solution (crests outgrow troughs). Rule: SPH if that crest reaches
    HEADROOM_FRACTION of the headroom H - d (ceiling impact, or spill over an open tank's
    walls) or if k1 c > SECOND_ORDER_STEEPNESS; second order if k1 c > LINEAR_STEEPNESS;
    linear otherwise. Returns {"model", "reason", "crest", "steepness", "headroom",
    "detuning", "beat_period"}.
    """
    times = output_times(scene)
    linear = solve_modal(scene, times, rtol=1e-8, atol=1e-10)
    second = solve_modal(scene, times, second_order=True, rtol=1e-8, atol=1e-10)
    amplitude = float(np.max(np.abs(np.asarray(wall_elevation(scene, linear)))))
    crest = float(np.max(np.asarray(wall_elevation(scene, second))))
    steepness = math.pi / scene.tank.length * amplitude
    headroom = scene.tank.height - scene.fluid.depth
    sigmas = list(scene.harmonic_frequencies)
    detuning = min((abs(s / scene.omega1 - 1.0) for s in sigmas), default=float("inf"))
    beat = min((2 * math.pi / abs(scene.omega1 - s) for s in sigmas if s != scene.omega1),
               default=float("inf"))
    facts = (f"linear wall amplitude {amplitude:.3f} m, steepness k1*c = {steepness:.3f}; "
             f"second-order wall crest {crest:.3f} m = {crest / headroom:.0%} of the "
             f"{headroom:.3f} m headroom; |omega/omega1 - 1| = {detuning:.3f}, beat period "
             f"{beat:.1f} s vs run {scene.run.duration:g} s")
    if crest >= HEADROOM_FRACTION * headroom:
        where = "ceiling" if scene.tank.ceiling else "top of the walls"
        model, why = "sph", f"the crest reaches the {where}"
    elif steepness > SECOND_ORDER_STEEPNESS:
        model, why = "sph", (f"steepness above {SECOND_ORDER_STEEPNESS} (second order off "
                             "by more than 10 %)")
    elif steepness > LINEAR_STEEPNESS:
        model, why = "second_order", (f"steepness between {LINEAR_STEEPNESS} and "
                                      f"{SECOND_ORDER_STEEPNESS}")
    else:
        model, why = "linear", f"steepness below {LINEAR_STEEPNESS}"
    return dict(model=model, reason=f"{model}: {why}; {facts}", crest=crest,
                steepness=steepness, headroom=headroom, detuning=detuning, beat_period=beat)
