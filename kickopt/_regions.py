"""Region searches with optax: the clean goal nearest a point, and the goal most likely to
score under execution noise with its aim anywhere in a region.

Both are minimisations (no equality to hit), so they are optax's (DESIGN.md): Adam on a
smooth objective through the search's shooting RK4 (the derivatives ride through it as tangent
columns, :func:`kickopt._solve.flight_with_tangents`), several starts vmapped in one
``lax.fori_loop``, all in one ``jit``.

- :func:`nearest_clean_goal` minimises the distance of the crossing from the exact point with
  the clean-entry margin and the wall gap as log-barriers whose width shrinks over the run;
  its answer is then hit exactly by the point solver (:func:`kickopt.solve`), which also picks
  the least-effort kick for it.
- :func:`most_likely_goal` maximises the smoothed P(goal): ``log mean sigmoid(m_i / w)`` over
  fresh noise draws each step, ``m_i`` the clean-entry margin (and wall gap) of noisy kick
  ``i``, plus a log-barrier that keeps the noise-free crossing inside the region and 2 cm
  clear of the frame. Written as a
  log-sum-exp of log-sigmoids it stays informative where every draw misses.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from . import _programs
from ._arrays import as_array
from ._entry import smooth_entry_margin
from ._evaluate import kick_from_parameters
from ._kick import Kick
from ._solve import (
    SearchProblem,
    crossing_terms,
    effort,
    flight_with_tangents,
    params_of,
    unbounded,
    with_jacobian,
)

# Nearest clean goal: distance scale of the objective, barrier widths (start, end) and the
# margin the barriers aim for, m; Adam's step (logistic units) and iterations.
NEAREST_SCALE_M = 0.1
NEAREST_WIDTH_M = (0.05, 0.002)
NEAREST_SLACK_M = 0.006
NEAREST_LEARNING_RATE = 0.1
NEAREST_STEPS = 200
# Most likely goal: logistic width of "scores" (start, end), the region barrier's width, m;
# noise draws per step; Adam's step and iterations; draws of the final comparison of starts.
ROBUST_WIDTH_M = (0.3, 0.02)
ROBUST_REGION_WIDTH_M = 0.01
# The noise-free kick's clean-entry margin the robust search keeps, m.
ROBUST_NOMINAL_ENTRY_M = 0.02
ROBUST_SAMPLES = 8
ROBUST_LEARNING_RATE = 0.2
ROBUST_STEPS = 150
ROBUST_CHECK_SAMPLES = 256
ROBUST_CHECK_WIDTH_M = 0.003


class RegionResult(NamedTuple):
    """The best start of a region search (search integrator; verify before trusting it).

    Attributes:
        kick: the kick.
        crossing_xz_m: its noise-free crossing of the goal plane (x, z), m.
        crossed: whether it crossed the goal plane.
        entry_margin_m: smoothed clean-entry margin there, m.
        wall_gap_m: gap over/around the wall (10 without one), m.
        score: the search's measure of the start (nearest: distance from the exact point,
            m; most likely: the smoothed P(goal) over fixed draws).
        scores: that measure for every start.
    """

    kick: Kick
    crossing_xz_m: Float[Array, " 2"]
    crossed: Bool[Array, ""]
    entry_margin_m: Float[Array, ""]
    wall_gap_m: Float[Array, ""]
    score: Float[Array, ""]
    scores: Float[Array, " S"]


def _annealed(i, steps, widths, fraction):
    # Linear from widths[0] to widths[1] over `fraction` of the run, then held.
    start, end = widths
    return jnp.maximum(end, start + (end - start) * i / (fraction * steps))


def _margins(steps, problem: SearchProblem):
    state, rate, crossed, gap = crossing_terms(steps, problem)
    entry = smooth_entry_margin(state[:3], state[3:6], problem.scenario, rate[3:6])
    has_wall = problem.scenario.wall is not None
    wall = gap - problem.wall_m if has_wall else jnp.full_like(gap, 10.0)
    return state, crossed, entry, wall, gap


def _region_margin(x, z, region):
    return jnp.min(jnp.stack([x - region[0], region[1] - x, z - region[2], region[3] - z]))


def _adam(learning_rate, steps):
    # Adam with a cosine-decayed step over `steps` iterations.
    import optax  # a fifth of a second to import: only when a region search runs

    return optax.adam(optax.cosine_decay_schedule(learning_rate, steps, 0.05))


def _adam_loop(u0, problem: SearchProblem, value_and_grad, steps, learning_rate, key):
    # One Adam per start (vmapped), `steps` iterations in a fori_loop.
    optimiser = _adam(learning_rate, steps)
    mask = problem.free.astype(u0.dtype)

    def body(i, carry):
        u, state, key = carry
        key, sub = jax.random.split(key)
        keys = jax.random.split(sub, u.shape[0])
        grad = jax.vmap(lambda v, k: value_and_grad(v, k, i)[1])(u, keys) * mask
        updates, state = jax.vmap(optimiser.update)(grad, state)
        return u + updates, state, key

    u, _, _ = jax.lax.fori_loop(0, steps, body, (u0, jax.vmap(optimiser.init)(u0), key))
    return u


def _nearest_unjitted(starts, problem: SearchProblem):
    u0 = jax.vmap(lambda p: unbounded(p, problem.bounds))(starts)
    target = problem.target

    def objective(steps, width):
        state, crossed, entry, wall, _ = _margins(steps, problem)
        distance2 = ((state[0] - target[0]) ** 2 + (state[2] - target[1]) ** 2) / (
            2.0 * NEAREST_SCALE_M**2)
        barrier = -(jax.nn.log_sigmoid((entry - NEAREST_SLACK_M) / width)
                    + jax.nn.log_sigmoid((wall - NEAREST_SLACK_M) / width))
        # Short of the line: its end point's shortfall pulls it on.
        short = jnp.where(crossed, 0.0, state[1] ** 2 / (2.0 * NEAREST_SCALE_M**2))
        return distance2 + barrier + short, None

    def value_and_grad(u, key, i):
        width = _annealed(i, NEAREST_STEPS, NEAREST_WIDTH_M, 0.7)
        value, grad, _ = with_jacobian(lambda s: objective(s, width),
                                       flight_with_tangents(u, problem))

        def effort_of(v):
            return effort(params_of(v, problem.free, problem.fixed, problem.bounds))

        tie, d_tie = jax.value_and_grad(effort_of)(u)  # among equally near kicks, the easiest
        return value + 1e-3 * tie, grad + 1e-3 * d_tie

    u = _adam_loop(u0, problem, value_and_grad, NEAREST_STEPS, NEAREST_LEARNING_RATE,
                   jax.random.PRNGKey(0))

    def judge(v):
        state, crossed, entry, wall, gap = _margins(flight_with_tangents(v, problem).column(0),
                                                    problem)
        distance = jnp.hypot(state[0] - target[0], state[2] - target[1])
        return state, crossed, entry, wall, gap, distance

    state, crossed, entry, wall, gap, distance = jax.vmap(judge)(u)
    clean = crossed & (entry > 0.0) & (wall >= 0.0)
    scores = jnp.where(clean, distance, jnp.inf)
    best = jnp.argmin(jnp.where(clean, distance, 1e6 + distance))
    p = params_of(u[best], problem.free, problem.fixed, problem.bounds)
    return RegionResult(kick_from_parameters(p), state[best, jnp.array([0, 2])], crossed[best],
                        entry[best], gap[best], scores[best], scores)


def _robust_unjitted(starts, problem: SearchProblem, key):
    u0 = jax.vmap(lambda p: unbounded(p, problem.bounds))(starts)
    region = problem.region

    def draw_scores(steps, width):
        state, crossed, entry, wall, _ = _margins(steps, problem)
        margin = jnp.minimum(entry, wall)
        # A draw short of the line scores by how far short it is (informative, never 1).
        score = jnp.where(crossed, jax.nn.log_sigmoid(margin / width),
                          jax.nn.log_sigmoid((state[1] - 1.0) / width))
        return score, None

    def aim(steps):
        state, crossed, entry, _, _ = _margins(steps, problem)
        # The noise-free kick itself: in the region, and a clean goal with room to spare
        # (where the best spread of the draws would put it on the edge of the frame).
        inside = jnp.minimum(_region_margin(state[0], state[2], region),
                             entry - ROBUST_NOMINAL_ENTRY_M)
        return jnp.where(crossed, jax.nn.log_sigmoid(inside / ROBUST_REGION_WIDTH_M), -10.0), None

    def log_p_parts(u, eps, width):
        # The noise-free flight rides along with the draws as a zero shift: one copy of the
        # integrator in the loop body, not two (compile 12.9 -> 10.7 s of CPU, under load).
        shifts = jnp.concatenate([jnp.zeros_like(eps[:1]), eps]) * problem.sigma
        flights = jax.vmap(lambda e: flight_with_tangents(u, problem, e))(shifts)
        draws = jax.tree.map(lambda a: a[1:], flights)
        values, grads, _ = jax.vmap(lambda f: with_jacobian(lambda s: draw_scores(s, width),
                                                            f))(draws)
        nominal = jax.tree.map(lambda a: a[0], flights)
        aim_value, aim_grad, _ = with_jacobian(aim, nominal)
        grad = jax.nn.softmax(values) @ grads + aim_grad
        return (jax.scipy.special.logsumexp(values), aim_value, grad,
                _margins(nominal.column(0), problem))

    optimiser = _adam(ROBUST_LEARNING_RATE, ROBUST_STEPS)
    mask = problem.free.astype(u0.dtype)
    key, check_key = jax.random.split(key)
    check = jax.random.normal(check_key, (ROBUST_CHECK_SAMPLES, 5), u0.dtype)
    checks = ROBUST_CHECK_SAMPLES // ROBUST_SAMPLES

    # ROBUST_STEPS steps of Adam, then `checks` more passes of the same body with u held,
    # which score every start on the same ROBUST_CHECK_SAMPLES draws, ROBUST_SAMPLES at a
    # time, at a narrow width (close to the Monte Carlo P). One body, so one copy of the
    # flight and its tangents in the program, not three (the check and the nominal flights
    # were copies of their own): its executable 3.3 -> 2.6 MB, less to load on a warm start
    # (benchmarks/README.md, "Region targets and the robust search").
    def body(i, carry):
        u, state, key, lse, _, _ = carry
        key, sub = jax.random.split(key)
        keys = jax.random.split(sub, u.shape[0])
        checking = i >= ROBUST_STEPS
        width = jnp.where(checking, ROBUST_CHECK_WIDTH_M,
                          _annealed(i, ROBUST_STEPS, ROBUST_WIDTH_M, 0.6))
        fixed = jax.lax.dynamic_slice_in_dim(
            check, jnp.maximum(i - ROBUST_STEPS, 0) * ROBUST_SAMPLES, ROBUST_SAMPLES)

        def one(v, k):
            eps = jnp.where(checking, fixed, jax.random.normal(k, (ROBUST_SAMPLES, 5), v.dtype))
            return log_p_parts(v, eps, width)

        draws_lse, aim_value, grad, margins = jax.vmap(one)(u, keys)
        updates, new_state = jax.vmap(optimiser.update)(-grad * mask, state)
        u = jnp.where(checking, u, u + updates)
        state = jax.tree.map(lambda old, new: jnp.where(checking, old, new), state, new_state)
        lse = jnp.where(checking, jnp.logaddexp(lse, draws_lse), lse)
        return u, state, key, lse, aim_value, margins

    shapes = jax.eval_shape(jax.vmap(lambda v: log_p_parts(v, check[:ROBUST_SAMPLES], 1.0)), u0)
    lse, aim_value, _, margins = jax.tree.map(lambda a: jnp.zeros(a.shape, a.dtype), shapes)
    carry = (u0, jax.vmap(optimiser.init)(u0), key, lse - jnp.inf, aim_value, margins)
    u, _, _, lse, aim_value, margins = jax.lax.fori_loop(0, ROBUST_STEPS + checks, body, carry)
    scores = jnp.exp(lse - jnp.log(ROBUST_CHECK_SAMPLES) + aim_value)
    state, crossed, entry, wall, gap = margins
    inside = jax.vmap(lambda s: _region_margin(s[0], s[2], region))(state)
    usable = crossed & (inside >= 0.0) & (entry > 0.5 * ROBUST_NOMINAL_ENTRY_M) & (wall >= 0.0)
    best = jnp.argmax(jnp.where(usable, scores, -1.0 + scores))
    p = params_of(u[best], problem.free, problem.fixed, problem.bounds)
    return RegionResult(kick_from_parameters(p), state[best, jnp.array([0, 2])], crossed[best],
                        entry[best], gap[best], scores[best], scores)


def nearest_clean_goal(problem: SearchProblem, starts: Float[Array, "S 5"]) -> RegionResult:
    """The clean goal nearest ``problem.target`` (approximately: the barrier's last width,
    2 mm, is its resolution), by Adam in one ``jit``.

    Arguments:
        problem: from :func:`kickopt._solve.search_problem` (its target is the exact point).
        starts: starting kicks, ``(S, 5)`` SI parameters.

    Returns:
        The best start's :class:`RegionResult` (``score``: distance from the point, m;
        ``inf`` where no start entered cleanly).
    """
    return _programs.call("nearest", _nearest_unjitted, starts, problem)


def most_likely_goal(problem: SearchProblem, starts: Float[Array, "S 5"],
                     seed: int = 0) -> RegionResult:
    """The kick most likely to score under ``problem.sigma`` whose noise-free crossing lies
    in ``problem.region``, by Adam in one ``jit`` with fresh noise draws each step.

    Arguments:
        problem: from :func:`kickopt._solve.search_problem` with a ``region``.
        starts: starting kicks, ``(S, 5)`` SI parameters.
        seed: seed of the noise draws.

    Returns:
        The best start's :class:`RegionResult` (``score``: smoothed P(goal) on 256 draws).
    """
    key = as_array(np.asarray(jax.random.key_data(jax.random.PRNGKey(seed))))
    return _programs.call("robust", _robust_with_key_data, starts, problem, key)


def _robust_with_key_data(starts, problem, key_data):
    # Raw key data (uint32s), not a typed key: it exports and caches like any array.
    return _robust_unjitted(starts, problem, jax.random.wrap_key_data(key_data,
                                                                      impl="threefry2x32"))


def spread_starts(first: np.ndarray, problem: SearchProblem, starts: np.ndarray,
                  count: int) -> np.ndarray:
    """``count`` starting kicks: ``first`` (e.g. the least-effort kick) and then ``starts``.

    Arguments:
        first: a kick's five SI parameters, or ``None``.
        problem: the search problem (for its bounds).
        starts: other candidates, ``(S, 5)``.
        count: how many to return.
    """
    rows = [] if first is None else [np.asarray(first, dtype=float)]
    rows += list(np.asarray(starts, dtype=float))
    lo, hi = np.asarray(problem.bounds.lo), np.asarray(problem.bounds.hi)
    rows = [np.clip(r, lo + 1e-3 * (hi - lo), hi - 1e-3 * (hi - lo)) for r in rows[:count]]
    return np.stack(rows)


def kick_parameters(kick: Kick) -> np.ndarray:
    """The five SI parameters of a kick as host floats."""
    return np.asarray([float(v) for v in tuple(kick)[:5]], dtype=float)

