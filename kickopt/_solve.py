"""The inverse problem: find the kick whose goal-plane crossing lands on a target.

Everything runs inside one ``jit``. Each free parameter is mapped to an unbounded variable by
a logistic (``p = lo + (hi - lo) sigmoid(u)``), so the bounds always hold. The search is a
projected Gauss-Newton iteration in a ``lax.while_loop``, batched over several starts with
``vmap``, on RK4 at 50 ms steps: minimum-norm steps drive the miss (and any wall-clearance
violation) to zero while a decaying gradient step on the preference, projected onto the
Jacobian's null space, slides along the solution manifold towards least effort (speed^2 and
spin^2) or highest smoothed P(goal) under execution noise (Monte Carlo, common random
numbers). Jacobians are forward mode (five unknowns). The best start is polished on the
caller's integrator. (optax L-BFGS with a zoom line search was measured first: 40
iterations took 7.8 s and a minute to compile on this problem, most starts stalling at the
non-smooth crossed/short switch, so it is not used.)

The caller verifies the result with :func:`kickopt.simulate`; nothing here reports a goal.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from ._flight import default_model, simulate
from ._integrate import RK4, AbstractIntegrator, Diffrax, Events
from ._kick import TWO_PI, Kick, launch_state
from ._models import AbstractModel
from ._outcome import Outcome, opening_margin, wall_clearance, woodwork_distance
from ._scenario import Scenario

PARAMETERS = ("speed", "elevation", "azimuth", "sidespin", "topspin")
PREFERENCES = ("effort", "robust")

# Search and polish-Jacobian integrator: the flight's time scales (drag ~2.5 s, spin decay
# 8 s) are long, so RK4 at 50 ms steps is within a micrometre of 2 ms steps at the goal line
# (measured on corners) for 40x fewer sequential steps, which is what a CPU scan costs.
SEARCH_STEP_S = 0.05
SEARCH_T_MAX_S = 3.5
# Polish on the caller's step grid but only this long: identical steps, so the crossing is
# bit-for-bit the one `simulate` finds, as long as it happens before this time.
POLISH_T_MAX_S = 3.5
# Scales that make the stage-1 objective dimensionless.
MISS_SCALE_M = 0.05
SPEED_SCALE_MPS = 20.0
SPIN_SCALE_RADPS = TWO_PI * 10.0
WALL_MARGIN_M = 0.005  # aim this far beyond the required wall clearance
SMOOTH_MARGIN_M = 0.03  # logistic width that turns "inside the opening" into a probability
SEARCH_ITERATIONS = 40
# Levenberg-Marquardt damping of the search steps (m^2; J J^T is of order 1 m^2).
DAMPING_M2 = 1e-4
PREFERENCE_STEP = 0.3
POLISH_ITERATIONS = 4
MISS_TOLERANCE_M = 1e-3
# Clean entry (Law 10): the whole ball must pass the line. Named targets are ``clearance``
# inside the frame at y = 0; half of that is left for the oblique path through the line, so
# the default requirement is ``clearance / 2`` between the ball and the frame while it enters.
ENTRY_FRACTION = 0.5


class Bounds(NamedTuple):
    """Box bounds on (speed, elevation, azimuth, sidespin, topspin), SI units."""

    lo: Float[Array, 5]
    hi: Float[Array, 5]


def default_bounds(max_speed_mps: float = 40.0, min_speed_mps: float = 5.0,
                   max_spin_rps: float = 15.0) -> Bounds:
    """The issue's defaults: speed 5-40 m/s, elevation -5..60 deg, azimuth ±60 deg, spin ±15 rev/s.

    Arguments:
        max_speed_mps, min_speed_mps: speed range, m/s.
        max_spin_rps: bound on |sidespin| and |topspin|, rev/s.

    Returns:
        The bounds.
    """
    spin = TWO_PI * max_spin_rps
    lo = [min_speed_mps, math.radians(-5.0), math.radians(-60.0), -spin, -spin]
    hi = [max_speed_mps, math.radians(60.0), math.radians(60.0), spin, spin]
    return Bounds(jnp.asarray(lo, dtype=float), jnp.asarray(hi, dtype=float))


class Noise(NamedTuple):
    """Execution noise: independent Gaussian standard deviations, SI units.

    Attributes:
        speed_mps, elevation_rad, azimuth_rad: launch errors.
        spin_radps: error of both sidespin and topspin.
    """

    speed_mps: float = 1.0
    elevation_rad: float = math.radians(1.0)
    azimuth_rad: float = math.radians(1.0)
    spin_radps: float = TWO_PI * 1.0

    def sigma(self) -> Float[Array, 5]:
        """Standard deviations in parameter order."""
        return jnp.asarray([self.speed_mps, self.elevation_rad, self.azimuth_rad,
                            self.spin_radps, self.spin_radps], dtype=float)


class SolveResult(NamedTuple):
    """What :func:`solve` found (not yet verified: see :func:`kickopt.simulate`).

    Attributes:
        kick: the polished kick.
        miss_m: distance of its crossing from the target in the goal plane (polish integrator).
        wall_clearance_m: gap over/around the wall (+inf without one), m.
        crossed: whether it crossed the goal plane.
        iterations: L-BFGS iterations of the chosen start plus Gauss-Newton polish steps.
        search_miss_m: the best stage-1 miss over all starts (coarse integrator), m.
        entry_margin_m: :func:`entry_margin` of the polished crossing, m.
    """

    kick: Kick
    miss_m: Float[Array, ""]
    wall_clearance_m: Float[Array, ""]
    crossed: Array
    iterations: Int[Array, ""]
    search_miss_m: Float[Array, ""]
    entry_margin_m: Float[Array, ""]


@jax.custom_jvp
def _finite_tangent(x):
    return x


@_finite_tangent.defjvp
def _finite_tangent_jvp(primals, tangents):
    # The woodwork distance is a Euclidean norm: its derivative is NaN where the path touches
    # a box (distance 0), and 0 * NaN would poison the whole Jacobian row.
    (x,), (t,) = primals, tangents
    return x, jnp.where(jnp.isfinite(t), t, 0.0)


def entry_margin(position_m, velocity_mps, scenario: Scenario, accel_mps2=None):
    """How cleanly a crossing enters: the least gap between the ball and the frame, m.

    The smaller of the clean-entry opening margin where the centre reaches ``y = r`` (the
    whole ball over the line; :func:`kickopt._outcome.classify`) and the woodwork distance
    minus the radius (:func:`kickopt._outcome.woodwork_distance`). Positive: a clean goal with
    that much room; negative: the ball clips a post or the bar, or is wide or over.

    Arguments:
        position_m, velocity_mps: ball centre and velocity where it crosses ``y = 0``.
        scenario: the goal and ball.
        accel_mps2: acceleration there (default zero), for the path bent across the line as
            :func:`kickopt._outcome.classify` judges it.

    Returns:
        The margin, m (differentiable where the crossing moves forward, ``vy > 0``).
    """
    r = scenario.ball_radius_m
    vy = jnp.maximum(velocity_mps[1], 1e-3)
    accel = jnp.zeros_like(velocity_mps) if accel_mps2 is None else accel_mps2
    tau = r / vy
    behind = position_m + tau * velocity_mps + 0.5 * tau * tau * accel
    opening = opening_margin(behind[0], behind[2], scenario)
    wood = woodwork_distance(position_m, velocity_mps.at[1].set(vy), scenario, accel) - r
    return jnp.minimum(_finite_tangent(opening), _finite_tangent(wood))


def _kick(p):
    return Kick(p[0], p[1], p[2], p[3], p[4], jnp.zeros_like(p[0]))


def _params(u, free, fixed, bounds):
    lo, hi = bounds
    return jnp.where(free, lo + (hi - lo) * jax.nn.sigmoid(u), fixed)


def _unbounded(p, bounds):
    lo, hi = bounds
    s = jnp.clip((p - lo) / (hi - lo), 1e-4, 1.0 - 1e-4)
    return jnp.log(s) - jnp.log1p(-s)


def _flight_terms(p, scenario, model, integrator):
    """Crossing point (or landing point), crossed flag and wall gap of a kick."""
    kick = _kick(p)
    events = Events(scenario.planes, scenario.ball_radius_m)
    sol = integrator.solve(model, launch_state(kick, scenario.ball_position_m), events)
    crossed = sol.plane_crossed[0]
    # Finite stand-ins where there is no crossing: NaN in either branch of a `where` would
    # poison the gradient.
    state = jnp.where(crossed, sol.plane_state[0], sol.end_state)
    if scenario.wall is not None:
        wall_state = jnp.where(sol.plane_crossed[1], sol.plane_state[1], sol.end_state)
        gap = wall_clearance(wall_state[:3], scenario.wall, scenario.ball_radius_m)
        gap = jnp.where(sol.plane_crossed[1], gap, 10.0)
    else:
        gap = jnp.asarray(10.0, state.dtype)
    return state, crossed, gap


# Jitted so that each of its many uses inside `_solve` (search, Jacobians, polish, robust
# samples) reuses one traced program instead of tracing the integrator again: tracing, not
# XLA, was most of a warm-cache `kickopt solve`.
_flight_terms_traced = eqx.filter_jit(_flight_terms)


def _residual(p, target, clearance_m, entry_m, entry_weight, scenario, model, integrator):
    """Miss (x, z), shortfall, wall-clearance and clean-entry violations; all in metres."""
    state, crossed, gap = _flight_terms_traced(p, scenario, model, integrator)
    position = state[:3]
    # A ball that lands short has no crossing point to compare: its landing x and
    # shortfall y < 0 (corner balls start beside the line, so y alone says little) count.
    short = jnp.where(crossed, 0.0, position[1])
    dx = position[0] - target[0]
    dz = position[2] - target[1]  # the landing z = r: a ball that lands is always far off
    wall = jnp.minimum(gap - clearance_m - WALL_MARGIN_M, 0.0)
    # Clean entry: a hinge on the entry margin, only once the ball crosses (a landing state
    # has no entry to judge; the shortfall term then pulls it to the line first).
    accel = model.vector_field(0.0, state)[3:6]
    entry = jnp.where(crossed, entry_margin(position, state[3:6], scenario, accel), entry_m)
    clean = entry_weight * jnp.minimum(entry - entry_m - WALL_MARGIN_M, 0.0)
    return jnp.stack([dx, dz, short, wall, clean]), gap


def _effort(p):
    return (p[0] / SPEED_SCALE_MPS) ** 2 + (p[3] ** 2 + p[4] ** 2) / SPIN_SCALE_RADPS**2


def _smooth_p_goal(p, eps, sigma, scenario, model, integrator, clearance_m):
    """P(goal) under noise, smoothed: logistic of the opening margin, common random numbers."""
    r = scenario.ball_radius_m
    half, height = 0.5 * scenario.goal_width_m - r, scenario.goal_height_m - r

    def one(e):
        state, crossed, gap = _flight_terms_traced(p + sigma * e, scenario, model, integrator)
        position = state[:3]
        inside = jnp.minimum(half - jnp.abs(position[0]), height - position[2])
        score = jax.nn.sigmoid(inside / SMOOTH_MARGIN_M) * jax.nn.sigmoid(gap / SMOOTH_MARGIN_M)
        return jnp.where(crossed, score, 0.0)

    return jnp.mean(jax.vmap(one)(eps))


def _polish_integrator(integrator: AbstractIntegrator) -> AbstractIntegrator:
    if isinstance(integrator, RK4):
        return RK4(step_s=integrator.step_s, t_max_s=min(integrator.t_max_s, POLISH_T_MAX_S),
                   newton_iterations=integrator.newton_iterations)
    if isinstance(integrator, Diffrax):
        import diffrax

        return eqx.tree_at(lambda i: i.adjoint, integrator, diffrax.ForwardMode())
    return integrator


def _projected_newton(u, res_fn, pref_fn, free, iterations, step):
    """Gauss-Newton onto ``res_fn(u) = 0`` plus descent of ``pref_fn`` along that manifold.

    Each step is ``-J⁺ r - step (I - J⁺ J) ∇pref``: the minimum-norm correction of the miss
    and a gradient step on the preference projected onto the null space of the Jacobian (the
    directions that keep the crossing where it is). The two residual-free components converge
    together: quadratically for the miss, linearly for the preference.
    """
    eye = jnp.eye(u.shape[0])

    def step_fn(carry):
        u, _, _, k = carry
        jac, res = jax.jacfwd(lambda v: (res_fn(v),) * 2, has_aux=True)(u)
        jac = jnp.where(free[None, :], jac, 0.0)
        gram = jac @ jac.T + DAMPING_M2 * jnp.eye(res.shape[0])
        pinv = jac.T @ jnp.linalg.inv(gram)
        grad = jnp.where(free, jax.grad(pref_fn)(u), 0.0)
        tangent = -(eye - pinv @ jac) @ grad
        # Only descend the preference once the miss is small: far away, the linearisation
        # that defines the manifold is not to be trusted.
        near = jnp.linalg.norm(res) < 0.05
        # A decaying preference step: the miss correction then always wins in the end.
        du = -pinv @ res + jnp.where(near, step * 0.9 ** k * tangent, 0.0)
        du = jnp.clip(du, -0.5, 0.5)
        return u + du, jnp.linalg.norm(res), jnp.linalg.norm(jnp.where(near, tangent, 1.0)), k + 1

    def cond(carry):
        _, miss, tangent, k = carry
        return (k < iterations) & ((miss > 1e-9) | (tangent > 1e-4))

    u, miss, _, k = jax.lax.while_loop(
        cond, step_fn, (u, jnp.asarray(1.0), jnp.asarray(1.0), jnp.asarray(0))
    )
    return u, k


@eqx.filter_jit
def _solve(starts, free, fixed, bounds, target, clearance_m, entry_m, entry_weight, eps, sigma,
           robust, scenario, model, integrator):
    search = RK4(step_s=SEARCH_STEP_S, t_max_s=min(SEARCH_T_MAX_S, integrator.t_max_s))
    polish = _polish_integrator(integrator)

    def res_u(u, integ):
        p = _params(u, free, fixed, bounds)
        return _residual(p, target, clearance_m, entry_m, entry_weight, scenario, model,
                         integ)[0]

    def pref_u(u):
        p = _params(u, free, fixed, bounds)
        if robust:
            prob = _smooth_p_goal(p, eps, sigma, scenario, model, search, clearance_m)
            return -jnp.log(prob + 1e-6) + 1e-3 * _effort(p)
        return _effort(p)

    u0 = jax.vmap(lambda p: _unbounded(p, bounds))(starts)
    u1, k1 = jax.vmap(
        lambda u: _projected_newton(u, lambda v: res_u(v, search), pref_u, free,
                                    SEARCH_ITERATIONS, PREFERENCE_STEP)
    )(u0)
    misses = jax.vmap(lambda u: jnp.linalg.norm(res_u(u, search)))(u1)
    misses = jnp.where(jnp.isfinite(misses), misses, jnp.inf)
    prefs = jax.vmap(pref_u)(u1)
    # Among starts that reach the target, the preferred one; else the nearest.
    best = jnp.argmin(jnp.where((misses < 1e-5) & jnp.isfinite(prefs), prefs, 1e6 + misses))
    u = u1[best]

    def polish_step(carry):
        # Jacobian from the search integrator (within a micrometre of the fine one), residual
        # from the caller's: the fixed point is exactly the caller's solution.
        u, res, k = carry
        jac = jnp.where(free[None, :], jax.jacfwd(res_u)(u, search), 0.0)
        gram = jac @ jac.T + 1e-10 * jnp.eye(res.shape[0])
        u_new = u + jnp.clip(-jac.T @ jnp.linalg.solve(gram, res), -0.1, 0.1)
        res_new = res_u(u_new, polish)
        # Keep the better point: the polish must never make the search's answer worse.
        better = jnp.linalg.norm(res_new) < jnp.linalg.norm(res)
        return jnp.where(better, u_new, u), jnp.where(better, res_new, res), jnp.where(
            better, k + 1, POLISH_ITERATIONS)

    def polish_cond(carry):
        _, res, k = carry
        return (k < POLISH_ITERATIONS) & (jnp.linalg.norm(res) > 1e-8)

    u, _, k2 = jax.lax.while_loop(polish_cond, polish_step, (u, res_u(u, polish), jnp.asarray(0)))
    p = _params(u, free, fixed, bounds)
    state, crossed, gap = _flight_terms_traced(p, scenario, model, polish)
    position = state[:3]
    miss = jnp.hypot(position[0] - target[0], position[2] - target[1])
    entry = entry_margin(position, state[3:6], scenario, model.vector_field(0.0, state)[3:6])
    return p, miss, gap, crossed, k1[best] + k2, misses, entry


def _starts(scenario: Scenario, target, fixed: Float[Array, 5], free, bounds: Bounds,
            num_starts: int) -> np.ndarray:
    """Deterministic spread of starting kicks: elevations and sidespins, aimed at the target."""
    ball = np.asarray(scenario.ball_position_m)
    to_goal = -ball[:2] / np.linalg.norm(ball[:2])
    to_target = np.array([target[0], 0.0]) - ball[:2]
    to_target = to_target / np.linalg.norm(to_target)
    # Clockwise angle from the goal-centre line to the target line (the azimuth convention).
    aim = math.atan2(to_goal[0] * to_target[1] - to_goal[1] * to_target[0],
                     float(np.dot(to_goal, to_target)))
    aim = -aim
    lo, hi = np.asarray(bounds.lo), np.asarray(bounds.hi)
    fixed = np.asarray(fixed)
    free = np.asarray(free)
    elevations = np.radians([8.0, 18.0, 28.0, 40.0, 13.0, 23.0, 34.0, 48.0])
    sidespins = TWO_PI * np.array([6.0, -6.0, 3.0, -3.0, -6.0, 6.0, -3.0, 3.0])
    speeds = np.array([24.0, 24.0, 28.0, 28.0, 20.0, 20.0, 32.0, 32.0])
    rows = []
    for i in range(num_starts):
        j = i % 8
        guess = np.array([speeds[j] + 2.0 * (i // 8), elevations[j], aim, sidespins[j], 0.0])
        row = np.where(free, guess, fixed)
        rows.append(np.clip(row, lo + 1e-3 * (hi - lo), hi - 1e-3 * (hi - lo)))
    return np.stack(rows)


def solve(
    scenario: Scenario,
    target_xz_m,
    model: AbstractModel | None = None,
    integrator: AbstractIntegrator | None = None,
    *,
    free: tuple[str, ...] = ("speed", "elevation", "azimuth", "sidespin"),
    fixed: Kick | None = None,
    bounds: Bounds | None = None,
    prefer: str = "effort",
    noise: Noise | None = None,
    clearance_m: float = 0.05,
    entry_clearance_m: float | None = 0.025,
    num_starts: int = 8,
    num_noise_samples: int = 32,
    seed: int = 0,
) -> SolveResult:
    """Find the kick whose goal-plane crossing is ``target_xz_m``.

    Arguments:
        scenario: where the ball is kicked from.
        target_xz_m: (x, z) of the ball centre in the goal plane, m.
        model: flight model (default ``aero`` for the scenario's ball).
        integrator: the integrator the result must satisfy (default ``RK4()``).
        free: searched parameters, a subset of :data:`PARAMETERS`.
        fixed: values of the other parameters (default 20 m/s, 20 deg, 0, 0, 0).
        bounds: box bounds (default :func:`default_bounds`).
        prefer: ``"effort"`` (least speed and spin) or ``"robust"`` (most likely to score
            under ``noise``) among the kicks that hit the target.
        noise: execution noise for ``robust`` (default :class:`Noise`).
        clearance_m: required gap over a free kick's wall, m.
        entry_clearance_m: required :func:`entry_margin` (the ball enters this far from the
            posts and bar, the whole ball over the line), m; ``None`` searches for the target
            alone (the result may then be woodwork: see :func:`kickopt.simulate`).
        num_starts: multi-start batch size.
        num_noise_samples: Monte Carlo samples (common random numbers) in the robust objective.
        seed: PRNG seed of those samples.

    Returns:
        A :class:`SolveResult`; verify it with :func:`kickopt.simulate` before trusting it.
    """
    unknown = set(free) - set(PARAMETERS)
    if unknown or not free:
        raise ValueError(f"free parameters {sorted(unknown) or '(none)'}: choose from "
                         f"{', '.join(PARAMETERS)}")
    if prefer not in PREFERENCES:
        raise ValueError(f"prefer {prefer!r}: valid choices are {', '.join(PREFERENCES)}")
    model = default_model(scenario) if model is None else model
    integrator = RK4() if integrator is None else integrator
    bounds = default_bounds() if bounds is None else bounds
    noise = Noise() if noise is None else noise
    fixed = Kick(20.0, math.radians(20.0), 0.0) if fixed is None else fixed
    fixed_p = jnp.asarray([float(v) for v in tuple(fixed)[:5]], dtype=float)
    free_mask = np.array([name in free for name in PARAMETERS])
    target = jnp.asarray(target_xz_m, dtype=float)
    starts = jnp.asarray(_starts(scenario, np.asarray(target), fixed_p, free_mask, bounds,
                                 num_starts))
    if prefer == "robust":
        eps = jax.random.normal(jax.random.PRNGKey(seed), (num_noise_samples, 5), dtype=float)
    else:
        eps = jnp.zeros((1, 5), dtype=float)
    # Traced numbers, not static: switching the entry constraint off does not recompile.
    entry_m = jnp.asarray(0.0 if entry_clearance_m is None else entry_clearance_m, dtype=float)
    entry_weight = jnp.asarray(0.0 if entry_clearance_m is None else 1.0, dtype=float)
    p, miss, gap, crossed, iterations, search_miss, entry = _solve(
        starts, jnp.asarray(free_mask), fixed_p, bounds, target,
        jnp.asarray(clearance_m, dtype=float), entry_m, entry_weight, eps, noise.sigma(),
        prefer == "robust", scenario, model, integrator,
    )
    return SolveResult(_kick(p), miss, gap, crossed, iterations, jnp.min(search_miss), entry)


@eqx.filter_jit
def _outcomes(kicks, scenario, model, integrator):
    flights = jax.vmap(lambda k: simulate(k, scenario, model, integrator))(kicks)
    return flights.outcome, flights.wall_clearance_m


def evaluation_integrator(integrator: AbstractIntegrator) -> RK4:
    """The RK4 used for Monte Carlo P(goal) and tolerance scans: 5 ms steps (10^4 flights)."""
    return RK4(step_s=SEARCH_STEP_S,
               t_max_s=min(integrator.t_max_s, 4.0))


def p_goal(
    kick: Kick,
    scenario: Scenario,
    model: AbstractModel,
    noise: Noise,
    *,
    num_samples: int = 10_000,
    seed: int = 0,
    clearance_m: float = 0.0,
    integrator: AbstractIntegrator | None = None,
) -> float:
    """Monte Carlo probability that the kick scores under execution noise.

    Arguments:
        kick: the intended kick.
        scenario, model: as for :func:`kickopt.simulate`.
        noise: Gaussian execution errors.
        num_samples: Monte Carlo samples.
        seed: PRNG seed (fixed seeds give common random numbers across kicks).
        clearance_m: a free kick's wall must also be cleared by this much.
        integrator: default :func:`evaluation_integrator` of ``RK4()``.

    Returns:
        The fraction of simulated noisy kicks that are goals.
    """
    integrator = evaluation_integrator(RK4()) if integrator is None else integrator
    p = jnp.asarray([float(v) for v in tuple(kick)[:5]], dtype=float)
    eps = jax.random.normal(jax.random.PRNGKey(seed), (num_samples, 5), dtype=float)
    batch = p + eps * noise.sigma()
    kicks = Kick(*(batch[:, i] for i in range(5)), jnp.zeros(num_samples))
    codes, gaps = _outcomes(kicks, scenario, model, integrator)
    ok = (np.asarray(codes) == Outcome.GOAL) & (np.asarray(gaps) >= clearance_m)
    return float(np.mean(ok))


# How far each parameter is scanned for its tolerance window (CLI units: m/s, deg, rev/s).
TOLERANCE_SPAN = {"speed": 6.0, "elevation": 6.0, "azimuth": 6.0, "sidespin": 6.0,
                  "topspin": 6.0}
TOLERANCE_POINTS = 121


def tolerances(
    kick: Kick,
    scenario: Scenario,
    model: AbstractModel,
    parameters: tuple[str, ...],
    *,
    clearance_m: float = 0.0,
    integrator: AbstractIntegrator | None = None,
) -> dict[str, dict[str, float | None]]:
    """How far each parameter alone may deviate (below, above) and the kick still scores.

    Arguments:
        kick: the kick.
        scenario, model: as for :func:`kickopt.simulate`.
        parameters: names from :data:`PARAMETERS`.
        clearance_m: required wall clearance.
        integrator: default :func:`evaluation_integrator` of ``RK4()``.

    Returns:
        ``{name: {"minus": ..., "plus": ..., "unit": ...}}`` in CLI units, resolved to
        ``span / (points - 1)``; ``None`` where the kick itself does not score, a bound of
        the scan where it scores to the end of the scan.
    """
    integrator = evaluation_integrator(RK4()) if integrator is None else integrator
    units = {"speed": ("m/s", 1.0), "elevation": ("deg", math.radians(1.0)),
             "azimuth": ("deg", math.radians(1.0)), "sidespin": ("rev/s", TWO_PI),
             "topspin": ("rev/s", TWO_PI)}
    p = np.asarray([float(v) for v in tuple(kick)[:5]])
    rows, grids = [], {}
    for name in parameters:
        i = PARAMETERS.index(name)
        span = TOLERANCE_SPAN[name]
        grid = np.linspace(-span, span, TOLERANCE_POINTS)
        grids[name] = grid
        batch = np.repeat(p[None], TOLERANCE_POINTS, axis=0)
        batch[:, i] += grid * units[name][1]
        rows.append(batch)
    batch = jnp.asarray(np.concatenate(rows))
    kicks = Kick(*(batch[:, i] for i in range(5)), jnp.zeros(batch.shape[0]))
    codes, gaps = _outcomes(kicks, scenario, model, integrator)
    ok = (np.asarray(codes) == Outcome.GOAL) & (np.asarray(gaps) >= clearance_m)
    out = {}
    for j, name in enumerate(parameters):
        good = ok[j * TOLERANCE_POINTS:(j + 1) * TOLERANCE_POINTS]
        grid = grids[name]
        mid = TOLERANCE_POINTS // 2
        if not good[mid]:
            out[name] = {"minus": None, "plus": None, "unit": units[name][0]}
            continue
        hi = mid
        while hi + 1 < TOLERANCE_POINTS and good[hi + 1]:
            hi += 1
        lo = mid
        while lo - 1 >= 0 and good[lo - 1]:
            lo -= 1
        out[name] = {"minus": float(-grid[lo]), "plus": float(grid[hi]),
                     "unit": units[name][0]}
    return out
