"""The inverse problem: find the kick whose goal-plane crossing lands on a target.

The search is one ``jit``: each free parameter is mapped to an unbounded variable by a
logistic (``p = lo + (hi - lo) sigmoid(u)``), so the bounds always hold, and several starts
run in one ``lax.while_loop`` of vmapped steps on a shooting RK4 at 100 ms steps (within
0.05 mm of 2 ms steps at the goal line). Far from the target the steps are
Gauss-Newton (minimum-norm, Levenberg-Marquardt damped) on the miss; near it they are
sequential quadratic programming: the preference (least effort: speed^2 + spin^2, or the
highest smoothed P(goal) under execution noise) is minimised subject to hitting the target,
with a BFGS model of the Lagrangian's curvature, the wall and clean-entry clearances as
inequality constraints in an active set, and exact forward-mode Jacobians of the crossing
through the integrator (tangent columns carried through its loop). The best start is the
preferred one among those that converged.

Why not optax: the problem is a root of two equations in four unknowns plus a preference on
the solution set and clearance inequalities, not an unconstrained minimisation. optax's
L-BFGS (zoom line search, in one ``jit``) on the squared miss, run from the same starts in
``benchmarks/bench_solve.py``, needs several line-search flights per step, ignores the
preference and the constraints, and stalls where the ball switches from crossing the line
to falling short; the numbers are in ``benchmarks/README.md`` ("Inverse solve"). DESIGN.md
names optax for the search; this module departs from it there, for those measured reasons.

The caller verifies the result with :func:`kickopt.simulate`; nothing here reports a goal.
"""

from __future__ import annotations

import enum
import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from . import _programs
from ._arrays import as_array
from ._entry import smooth_entry_margin
from ._evaluate import PARAMETERS, Noise, kick_from_parameters
from ._flight import default_model
from ._integrate import RK4, AbstractIntegrator
from ._kick import TWO_PI, Kick, launch_state
from ._models import AbstractModel
from ._outcome import wall_clearance
from ._scenario import Scenario
from ._shooting import Steps, crossings_on_steps, integrate_to_plane

PREFERENCES = ("effort", "robust")

# The flight's time scales (drag ~2.5 s, spin decay 8 s) are long: RK4 at 100 ms steps is
# within 0.05 mm of 2 ms steps at the goal line (15 random corners; tests/test_solve.py
# measures the round trip), for 10x fewer sequential steps, which is what a CPU loop costs.
SEARCH_STEP_S = 0.1
# Scales that make the preference dimensionless.
SPEED_SCALE_MPS = 20.0
SPIN_SCALE_RADPS = TWO_PI * 10.0
# The search aims this far beyond each required clearance, so that a converged kick that sits
# on a constraint still meets it after the caller's integrator re-judges it.
CONSTRAINT_SLACK_M = 0.005
# An inequality constraint joins the active set within this distance of its bound.
ACTIVE_BAND_M = 0.03
SMOOTH_MARGIN_M = 0.03  # logistic width that turns "inside the opening" into a probability
SEARCH_ITERATIONS = 60
GIVE_UP_ITERATIONS = 20
RESTORE_ITERATIONS = 5
# Gauss-Newton far from the target (metres of residual), SQP within it.
NEAR_M = 0.15
# A tangential step may leave the constraints by this much (the next normal step, Newton's
# method, returns quadratically).
STRAY_M = 0.15
# Levenberg-Marquardt damping of the Gauss-Newton steps (m^2; J J^T is of order 1 m^2).
DAMPING_M2 = 1e-4
# Largest step in the unbounded variables (a logistic unit is a quarter of the range).
MAX_STEP = 0.5
CONVERGED_MISS_M = 1e-7
# A start hits the target when its miss (search integrator) is below this.
HIT_M = 1e-6
INITIAL_RADIUS = 0.3
MAX_RADIUS = 1.0
RADIUS_SHRINK, RADIUS_GROW = 0.5, 1.5
MAX_CURVATURE = 1e3
CONVERGED_STEP = 1e-5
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
    return Bounds(as_array(lo, float), as_array(hi, float))


class SolveStatus(enum.IntEnum):
    """How a search or its verification ended (as diffrax's ``RESULTS``): ask the status,
    do not re-derive success from thresholds."""

    SUCCESSFUL = 0
    MISSED = 1  # no start put the ball on the target
    WALL = 2  # it hits the target but not over or around the wall with the clearance
    NOT_CLEAN = 3  # it hits the target but touches the frame or misses the opening
    NOT_A_GOAL = 4  # verified with the caller's integrator, the kick does not score
    OUTSIDE_REGION = 5  # the nearest clean goal lies outside the named region

    @property
    def message(self) -> str:
        """A short description for output."""
        return _STATUS_MESSAGES[self]


_STATUS_MESSAGES = {
    SolveStatus.SUCCESSFUL: "found",
    SolveStatus.MISSED: "no kick within the bounds reaches the target",
    SolveStatus.WALL: "the kick that reaches the target does not clear the wall",
    SolveStatus.NOT_CLEAN: "the kick that reaches the target does not enter cleanly",
    SolveStatus.NOT_A_GOAL: "the kick does not score when simulated",
    SolveStatus.OUTSIDE_REGION: "the nearest clean goal lies outside the target region",
}


class SolveResult(NamedTuple):
    """What :func:`solve` found (not yet verified: see :func:`kickopt.verify`).

    Attributes:
        kick: the chosen kick.
        result: its :class:`SolveStatus` code, judged on the search's integrator.
        miss_m: distance of its crossing from the target in the goal plane (search
            integrator), m.
        wall_clearance_m: gap over/around the wall (+inf without one), m.
        crossed: whether it crossed the goal plane.
        iterations: iterations of the chosen start.
        search_miss_m: the miss of every start, m.
        entry_margin_m: smoothed clean-entry margin of its crossing, m.
        preference: the chosen start's preference value (effort, or -log smoothed P(goal)).
    """

    kick: Kick
    result: Int[Array, ""]
    miss_m: Float[Array, ""]
    wall_clearance_m: Float[Array, ""]
    crossed: Bool[Array, ""]
    iterations: Int[Array, ""]
    search_miss_m: Float[Array, " S"]
    entry_margin_m: Float[Array, ""]
    preference: Float[Array, ""]


def params_of(u, free, fixed, bounds):
    """Kick parameters of the unbounded variables: a logistic between the bounds where free."""
    lo, hi = bounds
    return jnp.where(free, lo + (hi - lo) * jax.nn.sigmoid(u), fixed)


def unbounded(p, bounds):
    """The unbounded variables of kick parameters (inverse of :func:`params_of`)."""
    lo, hi = bounds
    s = jnp.clip((p - lo) / (hi - lo), 1e-4, 1.0 - 1e-4)
    return jnp.log(s) - jnp.log1p(-s)


class SearchProblem(eqx.Module):
    """What a search needs besides the unknowns: all numbers traced, so none recompiles."""

    free: Bool[Array, " 5"]
    fixed: Float[Array, " 5"]
    bounds: Bounds
    target: Float[Array, " 2"]
    region: Float[Array, " 4"]  # x_lo, x_hi, z_lo, z_hi of a region search (kickopt._regions)
    wall_m: Float[Array, ""]  # required gap over the wall, plus the slack
    entry_m: Float[Array, ""]  # required entry margin, plus the slack
    entry_weight: Float[Array, ""]  # 0 switches the clean-entry constraint off
    eps: Float[Array, "N 5"]  # common random numbers of the robust objective
    sigma: Float[Array, " 5"]
    scenario: Scenario
    model: AbstractModel
    step_s: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)


def flight_with_tangents(v, problem: SearchProblem, shift=0.0) -> Steps:
    """The search integrator's flight of the kick ``params(v) + shift`` up to the goal plane,
    with its derivatives in ``v`` carried as tangent columns (one per unknown)."""
    scenario = problem.scenario

    def launch(w):
        p = params_of(w, problem.free, problem.fixed, problem.bounds) + shift
        return launch_state(kick_from_parameters(p), scenario.ball_position_m)

    basis = jnp.eye(v.shape[0], dtype=v.dtype)
    y0, tangents = jax.vmap(lambda t: jax.jvp(launch, (v,), (t,)), out_axes=(None, 1))(basis)
    return integrate_to_plane(problem.model, jnp.concatenate([y0[:, None], tangents], axis=1),
                              scenario.planes, problem.step_s, problem.max_steps)


def with_jacobian(fn, steps: Steps):
    """``fn(steps)`` (a column of :class:`Steps` in, ``(value, aux)`` out) and the Jacobian of
    its value in the unknowns, pushed forward from the steps' tangent columns."""
    primal = steps.column(0)

    def value(*arrays):
        return fn(Steps(steps.found, *arrays))

    def push(*tangents):
        return jax.jvp(value, tuple(primal[1:]), tangents, has_aux=True)

    out, jac, aux = jax.vmap(push, in_axes=-1, out_axes=(None, -1, None))(*steps.tangents())
    return out, jac, aux


def crossing_terms(steps: Steps, problem: SearchProblem):
    """Goal-plane crossing (or end) state and rate, whether it crossed, and the wall gap."""
    scenario = problem.scenario
    hits = crossings_on_steps(steps, scenario.planes, problem.step_s)
    crossed = hits.crossed[0]
    state, rate = hits.state[0], hits.rate[0]
    if scenario.wall is not None:
        gap = wall_clearance(hits.state[1, :3], scenario.wall, scenario.ball_radius_m)
        # A ball that has not reached the wall's plane is not over it; one that never does
        # (it fell short of the goal plane too) is judged by its shortfall instead.
        gap = jnp.where(hits.crossed[1], gap, 10.0)
    else:
        gap = jnp.asarray(10.0, state.dtype)
    return state, rate, crossed, gap


class _Terms(NamedTuple):
    """A kick's constraint values (equalities, then inequalities >= 0) and its crossing."""

    values: Array
    state: Array
    crossed: Array
    gap: Array
    entry: Array


def _constraints(steps: Steps, problem: SearchProblem):
    """Equalities (miss x, miss z, shortfall) and inequalities (wall, entry), m, and the
    :class:`_Terms` they came from."""
    state, rate, crossed, gap = crossing_terms(steps, problem)
    position = state[:3]
    # A ball that never reaches the line (within the search's t_max) has no crossing point:
    # its end point's x, z and shortfall y < 0 stand in.
    short = jnp.where(crossed, 0.0, position[1])
    # Judged as if the ball crossed at the target: at a solution that is the same, and on the
    # way it makes the constraint one on the direction of arrival alone. (Taken at the actual
    # crossing, a target near a post makes it nearly a copy of the miss in x, and the two
    # near-parallel constraints stall the steps.)
    at_target = jnp.stack([problem.target[0], position[1], problem.target[1]])
    entry = smooth_entry_margin(at_target, state[3:6], problem.scenario, rate[3:6])
    entry_value = jnp.where(crossed, problem.entry_weight * (entry - problem.entry_m), 0.0)
    wall = gap - problem.wall_m if problem.scenario.wall is not None else jnp.zeros_like(gap)
    values = jnp.stack([position[0] - problem.target[0], position[2] - problem.target[1], short,
                        wall, entry_value])
    return values, _Terms(values, state, crossed, gap, entry)


NUM_EQUALITIES = 3


def effort(p):
    """Least-effort preference: ``(speed / 20 m/s)^2 + (spin / 10 rev/s)^2``."""
    return (p[0] / SPEED_SCALE_MPS) ** 2 + (p[3] ** 2 + p[4] ** 2) / SPIN_SCALE_RADPS**2


def _smooth_score(steps: Steps, problem: SearchProblem):
    """Smoothed chance that one noisy kick scores: logistic of its entry margin (and gap)."""
    state, rate, crossed, gap = crossing_terms(steps, problem)
    inside = smooth_entry_margin(state[:3], state[3:6], problem.scenario, rate[3:6])
    score = jax.nn.sigmoid(inside / SMOOTH_MARGIN_M)
    if problem.scenario.wall is not None:
        score = score * jax.nn.sigmoid(gap / SMOOTH_MARGIN_M)
    return jnp.where(crossed, score, 0.0), None


def _preference(u, problem: SearchProblem, robust: bool):
    """The preference at ``u`` and its gradient in ``u``."""
    def effort_of(v):
        return effort(params_of(v, problem.free, problem.fixed, problem.bounds))

    pref, grad = jax.value_and_grad(effort_of)(u)
    if not robust:
        return pref, grad

    # P(goal) under noise, smoothed, with common random numbers: each noisy kick's flight
    # carries its own derivatives.
    def one(e):
        score, d_score, _ = with_jacobian(lambda st: _smooth_score(st, problem),
                                           flight_with_tangents(u, problem, problem.sigma * e))
        return score, d_score

    scores, d_scores = jax.vmap(one)(problem.eps)
    p_goal, d_p_goal = jnp.mean(scores), jnp.mean(d_scores, axis=0)
    smoothed = p_goal + 1e-6
    return -jnp.log(smoothed) + 1e-3 * pref, -d_p_goal / smoothed + 1e-3 * grad


class _Carry(NamedTuple):
    u: Array  # the point to linearise at next (a trial step from u_acc)
    u_acc: Array  # the accepted point, with its terms, preference and derivatives
    terms: _Terms
    pref: Array
    projected: Array  # preference at u_acc corrected to first order onto the constraints
    jac: Array
    grad: Array
    hessian: Array  # BFGS model of the Lagrangian's Hessian in u
    lam: Array  # multipliers of the step from u_acc
    predicted: Array  # decrease of the quadratic model that step predicted
    radius: Array  # trust radius of the composite step (2-norm in u)
    tangent: Array  # size of that step
    fraction: Array  # fraction of the normal step it took
    normal: Array  # Gauss-Newton step onto the violated constraints from u_acc
    k: Array


def _violation(values):
    is_equality = jnp.arange(values.shape[0]) < NUM_EQUALITIES
    return jnp.where(is_equality, values, jnp.minimum(values, 0.0))


def _linearise(u, problem: SearchProblem, robust: bool):
    mask = problem.free.astype(u.dtype)
    _, jac, terms = with_jacobian(lambda steps: _constraints(steps, problem),
                                   flight_with_tangents(u, problem))
    pref, grad = _preference(u, problem, robust)
    return terms, pref, jac * mask[None, :], grad * mask


def _active_sets(values):
    is_equality = jnp.arange(values.shape[0]) < NUM_EQUALITIES
    return is_equality, is_equality | (values < 0.0), is_equality | (values < ACTIVE_BAND_M)


def _spd_solve(matrix, rhs):
    # Cholesky (LAPACK potrf): the systems here are symmetric positive definite, and an LU
    # solve would add pivot-permutation loops to the program.
    return jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(matrix), rhs)


def _normal_step(values, jac, active):
    """Minimum-norm (damped) Gauss-Newton step onto the active constraints."""
    num = values.shape[0]
    res = jnp.where(active, values, 0.0)
    jac_a = jnp.where(active[:, None], jac, 0.0)
    gram = jac_a @ jac_a.T + DAMPING_M2 * jnp.eye(num)
    return -jac_a.T @ _spd_solve(gram, res), jac_a


def _composite_step(values, jac, grad, hessian, radius, mask):
    """A normal step onto the constraints plus a tangential SQP step, in a trust region.

    The normal step is minimum-norm Gauss-Newton, cut to ``0.8 radius``; the tangential step
    minimises the quadratic model ``(g + B n).t + t.B.t/2`` along the active constraints
    (``J t = 0``) within the rest of the radius.

    Returns the step, the multipliers, the decrease of the preference's model that the
    tangential step predicts, and the fraction of the normal step taken.
    """
    num = values.shape[0]
    _, violated, candidate = _active_sets(values)
    hessian_factor = jax.scipy.linalg.cho_factor(hessian)

    def solve(active):
        n, jac_a = _normal_step(values, jac, active)
        n = n * mask
        size = jnp.linalg.norm(n)
        fraction = jnp.minimum(1.0, 0.8 * radius / (size + 1e-300))
        n = n * fraction
        h = grad + hessian @ n
        b_inv_jac = jax.scipy.linalg.cho_solve(hessian_factor, jac_a.T)
        b_inv_h = jax.scipy.linalg.cho_solve(hessian_factor, h)
        kkt = jac_a @ b_inv_jac + 1e-12 * jnp.eye(num)
        lam = _spd_solve(kkt, -jac_a @ b_inv_h)
        t = -(b_inv_h + b_inv_jac @ lam) * mask
        room = jnp.sqrt(jnp.maximum(radius**2 - (size * fraction) ** 2, 0.0))
        t = t * jnp.minimum(1.0, room / (jnp.linalg.norm(t) + 1e-300))
        return n, t, lam, fraction, h

    # An inequality in the band whose multiplier pulls inwards is not binding: drop it and
    # solve again (a violated one always stays). Two passes of one loop body: one copy of
    # the solve in the program.
    def refine(i, carry):
        active = jnp.where(i == 0, candidate, candidate & (violated | (carry[2] <= 0.0)))
        return solve(active)

    zeros = jnp.zeros_like(grad)
    first = (zeros, zeros, jnp.zeros(num, grad.dtype), jnp.zeros((), grad.dtype), zeros)
    n, t, lam, fraction, h = jax.lax.fori_loop(0, 2, refine, first)
    predicted = -(h @ t + 0.5 * t @ hessian @ t)
    return n + t, lam, predicted, fraction


def _search_step(c: _Carry, problem: SearchProblem, robust: bool) -> _Carry:
    """Linearise at the trial point, accept or reject it, and propose the next step.

    Far from the target (violation >= ``NEAR_M``) every Gauss-Newton step is taken. Near it,
    a composite step (normal onto the constraints plus tangential SQP, in a trust region) is
    accepted if it brings the ball markedly nearer the constraints, or if it lowers the
    preference corrected to first order onto the constraints, ``f + g.n``, as the model
    predicted: comparing raw preferences at points off the constraint set would penalise the
    curvature of the set itself and stall the steps (the Maratos effect).
    """
    mask = problem.free.astype(c.u.dtype)
    terms, pref, jac, grad = _linearise(c.u, problem, robust)
    values = terms.values
    first = c.k == 0
    _, violated, _ = _active_sets(values)
    viol_new = jnp.linalg.norm(_violation(values))
    viol_old = jnp.linalg.norm(_violation(c.terms.values))
    n_new = _normal_step(values, jac, violated)[0] * mask
    projected = pref + grad @ n_new
    # The trial came from a Gauss-Newton step (far away, or in the closing restoration).
    far_old = first | (viol_old >= NEAR_M) | (c.k > SEARCH_ITERATIONS - RESTORE_ITERATIONS)
    actual = c.projected - projected
    ratio = actual / jnp.maximum(c.predicted, 1e-300)
    model_ok = (actual >= 0.1 * c.predicted - 1e-12) & (viol_new < STRAY_M)
    restores = (viol_old > CONVERGED_MISS_M) & (viol_new <= viol_old * (1.0 - 0.1 * c.fraction))
    good = model_ok | restores
    accept = (far_old | good) & jnp.all(jnp.isfinite(values)) & jnp.isfinite(pref)
    grow = (ratio > 0.75) | (viol_new <= 0.5 * viol_old)
    radius = jnp.where(far_old, c.radius,
                       jnp.where(~good, RADIUS_SHRINK * c.radius,
                                 jnp.where(grow & (c.tangent >= 0.9 * c.radius),
                                           jnp.minimum(RADIUS_GROW * c.radius, MAX_RADIUS),
                                           c.radius)))
    # BFGS on the Lagrangian's gradient change over an accepted step, Powell-damped.
    s = c.u - c.u_acc
    lag_change = (grad + jac.T @ c.lam) - (c.grad + c.jac.T @ c.lam)
    b_s = c.hessian @ s
    s_b_s = s @ b_s
    s_y = s @ lag_change
    theta = jnp.where(s_y >= 0.2 * s_b_s, 1.0, 0.8 * s_b_s / (s_b_s - s_y + 1e-300))
    y = theta * lag_change + (1.0 - theta) * b_s
    update = -jnp.outer(b_s, b_s) / (s_b_s + 1e-300) + jnp.outer(y, y) / (s @ y + 1e-300)
    # Skipped where it would make the model ill-conditioned: near-parallel constraints (the
    # miss in x and the clean-entry margin at a corner target) give huge, opposite
    # multipliers whose curvature terms cancel only in exact arithmetic.
    new_hessian = c.hessian + update
    use = (accept & ~first & (s_b_s > 1e-24) & jnp.all(jnp.isfinite(update))
           & (jnp.max(jnp.abs(new_hessian)) < MAX_CURVATURE))
    hessian = jnp.where(use, new_hessian, c.hessian)
    pick = lambda new, old: jnp.where(accept, new, old)  # noqa: E731
    u_acc = pick(c.u, c.u_acc)
    terms = jax.tree.map(pick, terms, c.terms)
    pref, projected = pick(pref, c.pref), pick(projected, c.projected)
    jac, grad = pick(jac, c.jac), pick(grad, c.grad)
    normal = pick(n_new, c.normal)
    values = terms.values
    # The last iterations only restore the constraints (Gauss-Newton converges in a few):
    # a search that runs out of iterations still ends on the target, if not quite at the
    # preferred point of it.
    far = (jnp.linalg.norm(_violation(values)) >= NEAR_M) | (
        c.k >= SEARCH_ITERATIONS - RESTORE_ITERATIONS)
    du_near, lam, predicted, fraction = _composite_step(values, jac, grad, hessian, radius, mask)
    du = jnp.where(far, normal, du_near)
    du = du * jnp.minimum(1.0, MAX_STEP / (jnp.max(jnp.abs(du)) + 1e-30))
    return _Carry(u_acc + du, u_acc, terms, pref, projected, jac, grad, hessian,
                  jnp.where(far, 0.0, lam), jnp.where(far, 0.0, predicted), radius,
                  jnp.where(far, 1.0, jnp.linalg.norm(du)), jnp.where(far, 1.0, fraction),
                  normal, c.k + 1)


def _search_continues(c: _Carry):
    violation = _violation(c.terms.values)
    miss = jnp.max(jnp.abs(violation))
    stalled = (c.tangent < CONVERGED_STEP) | (c.radius < CONVERGED_STEP)
    converged = (c.k > 0) & (miss < CONVERGED_MISS_M) & stalled
    # A start still far from the target after this many Gauss-Newton steps, or one whose
    # trust region has collapsed, will not get there: stop it (under vmap every start
    # runs as long as the slowest).
    hopeless = ((c.k >= GIVE_UP_ITERATIONS) & (jnp.linalg.norm(violation) >= NEAR_M)) | (
        c.radius < 1e-9)
    return (c.k < SEARCH_ITERATIONS) & ~converged & ~hopeless


def _search_init(u0) -> _Carry:
    n, num = u0.shape[0], NUM_EQUALITIES + 2
    zero = jnp.zeros((), u0.dtype)
    terms = _Terms(jnp.full(num, 1e3, u0.dtype), jnp.zeros(9, u0.dtype), jnp.array(False),
                   zero, zero)
    return _Carry(u0, u0, terms, zero, zero, jnp.zeros((num, n), u0.dtype),
                  jnp.zeros(n, u0.dtype), jnp.eye(n, dtype=u0.dtype), jnp.zeros(num, u0.dtype),
                  zero, jnp.asarray(INITIAL_RADIUS, u0.dtype), jnp.asarray(1.0, u0.dtype),
                  jnp.asarray(1.0, u0.dtype), jnp.zeros(n, u0.dtype), jnp.asarray(0))


def _search_all(u0, problem: SearchProblem, robust: bool) -> _Carry:
    """All starts in one ``lax.while_loop`` of vmapped steps; a finished start stays put.

    The same as ``vmap`` of one start's loop, but the step is batched once as it is traced,
    where batching the loop would re-trace its whole body (twice, to find which carries are
    batched): the search's trace took 1.5-1.8 times as long that way.
    """
    continues = jax.vmap(_search_continues)
    step = jax.vmap(lambda c: _search_step(c, problem, robust))

    def body(c):
        go = continues(c)
        return jax.tree.map(
            lambda new, old: jnp.where(go.reshape((-1,) + (1,) * (old.ndim - 1)), new, old),
            step(c), c)

    return jax.lax.while_loop(lambda c: jnp.any(continues(c)), body, jax.vmap(_search_init)(u0))


def _search_unjitted(starts, problem: SearchProblem, robust: bool):
    u0 = jax.vmap(lambda p: unbounded(p, problem.bounds))(starts)
    final = _search_all(u0, problem, robust)
    values = final.terms.values
    misses = jnp.hypot(values[:, 0], values[:, 1]) + jnp.abs(values[:, 2])
    misses = jnp.where(jnp.isfinite(misses), misses, jnp.inf)
    violation = jnp.max(jnp.maximum(-values[:, NUM_EQUALITIES:], 0.0), axis=1)
    # Among starts that hit the target within the clearances, the preferred one; else the
    # nearest.
    ok = (misses < HIT_M) & (violation < CONSTRAINT_SLACK_M) & jnp.isfinite(final.pref)
    best = jnp.argmin(jnp.where(ok, final.pref, 1e6 + misses + violation))
    chosen = jax.tree.map(lambda leaf: leaf[best], final)
    p = params_of(chosen.u_acc, problem.free, problem.fixed, problem.bounds)
    terms = chosen.terms
    miss = jnp.where(terms.crossed, jnp.hypot(terms.values[0], terms.values[1]), jnp.inf)
    gap = terms.gap if problem.scenario.wall is not None else jnp.asarray(jnp.inf, miss.dtype)
    wall_short = terms.values[NUM_EQUALITIES] < -CONSTRAINT_SLACK_M
    entry_short = terms.values[NUM_EQUALITIES + 1] < -CONSTRAINT_SLACK_M
    result = jnp.select([misses[best] >= HIT_M, wall_short, entry_short],
                        [SolveStatus.MISSED, SolveStatus.WALL, SolveStatus.NOT_CLEAN],
                        SolveStatus.SUCCESSFUL)
    return SolveResult(kick_from_parameters(p), result, miss, gap, terms.crossed, chosen.k,
                       misses, terms.entry, chosen.pref)


def _search(starts, problem: SearchProblem, robust: bool):
    return _programs.call("search", _search_unjitted, starts, problem, robust)


def starting_kicks(scenario: Scenario, target, fixed: Float[Array, 5], free, bounds: Bounds,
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
    entry_clearance_m: float | None = 0.0,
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
    problem, starts = search_problem(
        scenario, target_xz_m, model, integrator, free=free, fixed=fixed, bounds=bounds,
        noise=noise, clearance_m=clearance_m, entry_clearance_m=entry_clearance_m,
        num_starts=num_starts,
        eps=(np.random.default_rng(seed).standard_normal((num_noise_samples, 5))
             if prefer == "robust" else np.zeros((1, 5))))
    robust = prefer == "robust"
    return _search(starts, problem, robust)


def search_problem(
    scenario: Scenario,
    target_xz_m,
    model: AbstractModel | None = None,
    integrator: AbstractIntegrator | None = None,
    *,
    free: tuple[str, ...] = ("speed", "elevation", "azimuth", "sidespin"),
    fixed: Kick | None = None,
    bounds: Bounds | None = None,
    noise: Noise | None = None,
    clearance_m: float = 0.05,
    entry_clearance_m: float | None = 0.0,
    num_starts: int = 8,
    eps=None,
    region=None,
    step_s: float = SEARCH_STEP_S,
) -> tuple[SearchProblem, Array]:
    """The :class:`SearchProblem` and starting kicks of a search (arguments as for
    :func:`solve`; ``eps``: the noise samples of the robust objective, ``(N, 5)``;
    ``region``: ``(x_lo, x_hi, z_lo, z_hi)`` for the region searches of
    :mod:`kickopt._regions`, default the target point itself; ``step_s``: the shooting
    integrator's step, s)."""
    model = default_model(scenario) if model is None else model
    integrator = RK4() if integrator is None else integrator
    bounds = default_bounds() if bounds is None else bounds
    noise = Noise() if noise is None else noise
    fixed = Kick(20.0, math.radians(20.0), 0.0) if fixed is None else fixed
    # Host-side numpy throughout: eager jnp operations would each compile a program.
    fixed_p = np.asarray([float(v) for v in tuple(fixed)[:5]], dtype=float)
    free_mask = np.array([name in free for name in PARAMETERS])
    target = np.asarray(target_xz_m, dtype=float)
    starts = as_array(starting_kicks(scenario, target, fixed_p, free_mask, bounds, num_starts))
    eps = np.zeros((1, 5)) if eps is None else np.asarray(eps, dtype=float)
    region = (np.repeat(target, 2) if region is None else np.asarray(region, dtype=float))
    # Traced numbers, not static: switching the entry constraint off does not recompile.
    # The search needs the geometry only: a scenario without its names (static fields) lets
    # corners, penalties and futsal kicks share one compiled program.
    geometry = Scenario(name="search", preset="search", ball_position_m=scenario.ball_position_m,
                        ball_radius_m=scenario.ball_radius_m, frame=scenario.frame,
                        surface=scenario.surface, pitch_width_m=scenario.pitch_width_m,
                        wall=scenario.wall)
    problem = SearchProblem(
        free=as_array(free_mask), fixed=as_array(fixed_p), bounds=bounds,
        target=as_array(target), region=as_array(region),
        wall_m=as_array(clearance_m + CONSTRAINT_SLACK_M),
        entry_m=as_array((0.0 if entry_clearance_m is None else entry_clearance_m)
                         + CONSTRAINT_SLACK_M),
        entry_weight=as_array(0.0 if entry_clearance_m is None else 1.0),
        eps=as_array(eps), sigma=noise.sigma(), scenario=geometry, model=model,
        step_s=step_s,
        max_steps=math.ceil(integrator.t_max_s / step_s - 1e-9),
    )
    return problem, starts


def prefetch_solve(*args, **kwargs) -> None:
    """Trace :func:`solve`'s program now and compile it in the background (CLI start-up;
    see :func:`kickopt._programs.prefetch`). Arguments as for :func:`solve`."""
    if _programs.enabled():
        with _programs.prefetching():
            solve(*args, **kwargs)


