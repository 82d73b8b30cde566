"""Many flights side by side: fixed-step RK4 on a structure of arrays, each flight integrated
until it is decided.

A sweep spends its time here. :meth:`RK4.solve <kickopt.RK4.solve>` under ``vmap`` keeps
each flight's state as one 9-vector and integrates every flight to ``t_max``, bracketing
five events at every step; here each component of the state is its own array over the
flights (the model's :meth:`~kickopt.AbstractModel.lanes_field`), so that every operation of
a step is elementwise over the flights, which XLA fuses and vectorises; a flight stops at
the step in which it crosses the goal plane or lands (what a sweep records is decided
there), and the loop stops when every flight of the block has stopped. The step of each
flight is the very step ``RK4.solve`` takes, and its events are located the same way, on the
step's cubic Hermite interpolant (:func:`kickopt._integrate.locate_on_steps`), after the
loop and once per flight.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from ._integrate import RK4, Events, event_matrix, locate_on_steps
from ._kick import Kick, launch_state

Lanes = tuple[Float[Array, " L"], ...]
"""A state over ``L`` flights: its nine components, each an ``(L,)`` array."""


def launch_lanes(kick: Kick, ball_position_m: Float[Array, 3], lanes: int) -> Lanes:
    """Launch states of ``lanes`` flights.

    Arguments:
        kick: the kicks; each field a scalar (the same for every flight) or ``(lanes,)``.
        ball_position_m: ball centre at launch, m.
        lanes: number of flights.

    Returns:
        The nine components of the launch states.
    """
    kicks = Kick(*(jnp.broadcast_to(v, (lanes,)) for v in kick))
    # In the kick's dtype (launch_state's axes are float64 under x64: a float32 sweep must
    # not be integrated in float64).
    states = jax.vmap(launch_state, in_axes=(0, None))(kicks, ball_position_m).astype(
        kicks.speed_mps.dtype)
    return tuple(states[:, i] for i in range(9))


def _step_function(h, unroll: bool):
    # The same stages, in the same order and with the same coefficients, as RK4.solve's
    # compact step: written out (1.7x faster) in the integration loop, in a lax.scan (one
    # copy of the vector field: a smaller program, compiled faster) where it runs once a
    # flight.
    stage_a = jnp.stack([0.0 * h, 0.5 * h, 0.5 * h, h])
    stage_w = jnp.stack([h / 6.0, 2.0 * (h / 6.0), 2.0 * (h / 6.0), h / 6.0])

    def advance(field, y):
        def stage(carry, coefficients):
            total, k = carry
            a, w = coefficients
            k = field(tuple(yi + a * ki for yi, ki in zip(y, k, strict=True)))
            return (tuple(t + w * ki for t, ki in zip(total, k, strict=True)), k), None

        zeros = tuple(jnp.zeros_like(yi) for yi in y)
        if unroll:
            carry = (zeros, zeros)
            for i in range(4):
                carry, _ = stage(carry, (stage_a[i], stage_w[i]))
            total = carry[0]
        else:
            (total, _), _ = jax.lax.scan(stage, (zeros, zeros), (stage_a, stage_w))
        return tuple(yi + ti for yi, ti in zip(y, total, strict=True))

    return advance


def _affine(row, state):
    return row[0] * state[0] + row[1] * state[1] + row[2] * state[2] - row[3]


def _where(mask, a: Lanes, b: Lanes) -> Lanes:
    return tuple(jnp.where(mask, x, y) for x, y in zip(a, b, strict=True))


class LaneSolution(NamedTuple):
    """What the judgement at the goal plane needs of a flight's
    :class:`~kickopt._integrate.Solution` (its fields of the same names), a leading axis of
    ``L``; each flight ends where it was decided: ``end_t_s`` and ``end_state`` are at the
    goal-plane crossing, else at the landing (``landed``), else at ``t_max``."""

    plane_crossed: Bool[Array, "L P"]
    plane_t_s: Float[Array, "L P"]
    plane_state: Float[Array, "L P 9"]
    plane_rate: Float[Array, "L P 9"]
    landed: Bool[Array, " L"]
    end_t_s: Float[Array, " L"]
    end_state: Float[Array, "L 9"]


class Decisions(NamedTuple):
    """Where each of ``N`` flights was decided (:func:`integrate_queue`).

    Attributes:
        start: the state at the start of the deciding step (at ``t_max`` where none), ``N``.
        t0_s: that step's start time, s.
        stopped: whether the flight was decided (crossed the goal plane or landed) before
            ``t_max``.
        wall_found: whether it crossed the second plane (a wall's) before that.
        wall_start, wall_t0_s: the state and time at the start of that crossing's step.
    """

    start: Lanes
    t0_s: Float[Array, " N"]
    stopped: Bool[Array, " N"]
    wall_found: Bool[Array, " N"]
    wall_start: Lanes
    wall_t0_s: Float[Array, " N"]


def integrate_queue(field_for, y0: Lanes, events: Events, integrator: RK4, lanes: int,
                    lane_data, touch_x_m=None) -> Decisions:
    """Integrate ``N`` flights, ``lanes`` at a time, each until it crosses the goal plane
    (the first plane) or lands, or leaves the pitch sideways, or reaches ``t_max``.

    The flights form a queue: a lane whose flight is decided takes the next flight waiting
    (in batches, once an eighth of the lanes is free), so every lane keeps working until
    the queue is empty, whatever the lengths of the flights. A flight's steps do not depend
    on the lane it runs in or when it started.

    Arguments:
        field_for: ``field_for(data)`` is the vector field (a
            :meth:`~kickopt.AbstractModel.lanes_field`) of the lanes whose flights have the
            per-flight data ``data`` (a pytree of ``(lanes, ...)`` arrays).
        y0: the launch states, ``N`` flights.
        events: the goal plane first, then at most one more (a wall's); the ground height.
        integrator: the RK4: its step and ``t_max``.
        lanes: flights integrated side by side (at most ``N``).
        lane_data: the per-flight data, a pytree of ``(N, ...)`` arrays.
        touch_x_m: a flight also stops (``stopped``, neither crossed nor landed: the whole
            flight decides it) at the end of a step with its centre beyond ``|x| =
            touch_x_m``; None: no such stop.

    Returns:
        The :class:`Decisions`.
    """
    dtype = y0[0].dtype
    total = y0[0].shape[0]
    lanes = min(lanes, total)
    h = jnp.asarray(integrator.step_s, dtype)
    num_planes = events.planes.shape[0]
    if num_planes > 2:
        raise ValueError("integrate_queue looks for the goal plane and at most one more")
    planes = events.planes.astype(dtype)
    ground_z = jnp.asarray(events.ground_z_m, dtype)
    advance = _step_function(h, unroll=True)
    n = integrator.num_steps
    refill_at = max(1, lanes // 8)
    touch_x = None if touch_x_m is None else jnp.asarray(touch_x_m, dtype)

    def take(tree, index):
        return jax.tree.map(lambda a: a[index], tree)

    def scatter(buffer, index, value):  # index ``total`` writes nothing
        return buffer.at[index].set(value, mode="drop")

    def body(carry):
        lane, out, queued = carry
        y, step, done, stopped, t0, kick, alive, data, w_found, w_y, w_t0 = lane
        y1 = advance(field_for(data), y)
        t = step.astype(dtype) * h
        crosses = (_affine(planes[0], y) <= 0.0) & (_affine(planes[0], y1) > 0.0)
        lands = (ground_z - y[2] <= 0.0) & (ground_z - y1[2] > 0.0)
        if touch_x_m is not None:
            lands = lands | (jnp.abs(y1[0]) > touch_x)
        stop = ~done & (crosses | lands)
        expire = ~done & ~stop & (step + 1 >= n)
        if num_planes == 2:
            hit = (~done & ~w_found & (_affine(planes[1], y) <= 0.0)
                   & (_affine(planes[1], y1) > 0.0))
            w_found, w_y, w_t0 = w_found | hit, _where(hit, y, w_y), jnp.where(hit, t, w_t0)
        # A decided flight keeps the state at the start of its deciding step; one that
        # reaches t_max keeps its last state.
        y = _where(done | stop, y, y1)
        t0 = jnp.where(stop, t, t0)
        stopped = stopped | stop
        done = done | stop | expire
        step = jnp.where(done, step, step + 1)
        lane = (y, step, done, stopped, t0, kick, alive, data, w_found, w_y, w_t0)
        free = done & alive
        count = jnp.sum(free)
        refill = (count >= refill_at) & (queued < total)
        lane, out, queued = jax.lax.cond(refill, flush, lambda *a: a, lane, out, queued)
        return lane, out, queued

    def flush(lane, out, queued):
        # Record the decided flights and give their lanes the next ones in the queue.
        y, step, done, stopped, t0, kick, alive, data, w_found, w_y, w_t0 = lane
        free = done & alive
        target = jnp.where(free, kick, total)
        out = jax.tree.map(lambda b, v: scatter(b, target, v), out,
                           (y, t0, stopped, w_found, w_y, w_t0))
        new = queued + jnp.cumsum(free) - 1
        has = free & (new < total)
        new = jnp.minimum(new, total - 1)
        fresh = take(y0, new)
        y = _where(free, fresh, y)
        kick = jnp.where(free, new, kick)
        alive = jnp.where(free, has, alive)
        data = jax.tree.map(lambda old, cur: jnp.where(
            free.reshape((-1,) + (1,) * (old.ndim - 1)), cur, old), data, take(lane_data, new))
        done = jnp.where(free, ~has, done)
        zero = jnp.zeros_like(free)
        stopped = jnp.where(free, zero, stopped)
        w_found = jnp.where(free, zero, w_found)
        step = jnp.where(free, 0, step)
        lane = (y, step, done, stopped, t0, kick, alive, data, w_found, w_y, w_t0)
        return lane, out, queued + jnp.sum(free)

    def cond(carry):
        lane, _, _ = carry
        return jnp.any(~lane[2])

    first = jnp.arange(lanes)
    zeros = jnp.zeros(lanes, dtype)
    no = jnp.zeros(lanes, bool)
    lane = (take(y0, first), jnp.zeros(lanes, jnp.int32), no, no, zeros, first,
            jnp.ones(lanes, bool), take(lane_data, first), no, take(y0, first), zeros)
    out = (tuple(jnp.zeros(total, dtype) for _ in range(9)), jnp.zeros(total, dtype),
           jnp.zeros(total, bool), jnp.zeros(total, bool),
           tuple(jnp.zeros(total, dtype) for _ in range(9)), jnp.zeros(total, dtype))
    lane, out, _ = jax.lax.while_loop(cond, body, (lane, out, jnp.asarray(lanes)))
    _, out, _ = flush(lane, out, jnp.asarray(total))
    return Decisions(*out)


def _locate(field, advance, start: Lanes, t0, rows_a, rows_c, h, iterations):
    """Roots of the affine events ``rows`` on the step from ``start`` at ``t0``: times,
    states and rates, ``(L, E)``, ``(L, E, 9)``, ``(L, E, 9)``, and the step's end."""
    end = advance(field, start)
    y0, y1 = jnp.stack(start, -1), jnp.stack(end, -1)
    f0, f1 = jnp.stack(field(start), -1), jnp.stack(field(end), -1)
    num = rows_a.shape[0]
    spread = lambda a: jnp.broadcast_to(a[:, None, :], (a.shape[0], num, 9))  # noqa: E731
    s, state, rate = jax.vmap(locate_on_steps, in_axes=(0, 0, 0, 0, None, None, None, None))(
        spread(y0), spread(f0), spread(y1), spread(f1), rows_a, rows_c, h, iterations)
    return t0[:, None] + s * h, state, rate, end


def decided_solution(field, decisions: Decisions, events: Events,
                     integrator: RK4) -> LaneSolution:
    """The :class:`LaneSolution` of flights from their :class:`Decisions`.

    Arguments:
        field: the flights' vector field (:meth:`~kickopt.AbstractModel.lanes_field`).
        decisions: where each flight was decided, ``L`` flights.
        events: as for :func:`integrate_queue`.
        integrator: the RK4.

    Returns:
        The LaneSolution: as ``RK4.solve`` under ``vmap`` gives for a contact-free flight,
        except where each flight ends (no plane is crossed after the goal plane).
    """
    y, t_stop, stopped = decisions.start, decisions.t0_s, decisions.stopped
    dtype = y[0].dtype
    h = jnp.asarray(integrator.step_s, dtype)
    n = integrator.num_steps
    a_all, c_all = event_matrix(events, dtype)
    planes = events.planes.astype(dtype)
    ground_z = jnp.asarray(events.ground_z_m, dtype)
    advance = _step_function(h, unroll=False)
    rows = jnp.asarray([0, a_all.shape[0] - 1])  # the goal plane and the ground
    event_t, event_state, event_rate, end = _locate(
        field, advance, y, t_stop, a_all[rows], c_all[rows], h, integrator.newton_iterations)
    crosses = stopped & (_affine(planes[0], y) <= 0.0) & (_affine(planes[0], end) > 0.0)
    lands = stopped & (ground_z - y[2] <= 0.0) & (ground_z - end[2] > 0.0)
    crossed = crosses & ~(lands & (event_t[:, 1] < event_t[:, 0]))
    landed = stopped & ~crossed
    end_t = jnp.where(crossed, event_t[:, 0],
                      jnp.where(landed, event_t[:, 1], jnp.asarray(n, dtype) * h))
    end_state = jnp.where(crossed[:, None], event_state[:, 0],
                          jnp.where(landed[:, None], event_state[:, 1], jnp.stack(y, -1)))

    nan = jnp.asarray(jnp.nan, dtype)
    plane_crossed = [crossed]
    plane_t = [jnp.where(crossed, event_t[:, 0], nan)]
    plane_state = [jnp.where(crossed[:, None], event_state[:, 0], nan)]
    plane_rate = [jnp.where(crossed[:, None], event_rate[:, 0], nan)]
    if planes.shape[0] == 2:
        t_w, state_w, rate_w, _ = _locate(field, advance, decisions.wall_start,
                                          decisions.wall_t0_s, a_all[1:2], c_all[1:2], h,
                                          integrator.newton_iterations)
        hit = decisions.wall_found & (t_w[:, 0] <= end_t)
        plane_crossed.append(hit)
        plane_t.append(jnp.where(hit, t_w[:, 0], nan))
        plane_state.append(jnp.where(hit[:, None], state_w[:, 0], nan))
        plane_rate.append(jnp.where(hit[:, None], rate_w[:, 0], nan))
    return LaneSolution(
        plane_crossed=jnp.stack(plane_crossed, -1),
        plane_t_s=jnp.stack(plane_t, -1),
        plane_state=jnp.stack(plane_state, 1),
        plane_rate=jnp.stack(plane_rate, 1),
        landed=landed,
        end_t_s=end_t,
        end_state=end_state,
    )
