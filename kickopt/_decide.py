"""Law 10 at the goal plane for many flights at once, as a sweep records it.

A sweep's outcomes are the whole flight's (:func:`kickopt.simulate`: bounces, the posts and
bar, the nets, the wall, the touch lines). Most flights meet none of them before they are
decided: they cross the goal plane in the air, clear of the frame, the ground and the wall,
and their contact-free flight (integrated side by side in :mod:`kickopt._lanes`) decides them
exactly. :func:`decide` judges those and marks the rest, the flights that land before the
line or pass within reach of the frame, the wall or a touch line, for the whole flight
(:func:`kickopt._sweep.sweep` integrates them again, in a second batched pass). The reach is
a bound: the path through the line's slab moves no faster than ``|v| T + |a| T²/2``, and the
distance to a convex solid, the ground or a line no faster than the path does.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from ._frame import inside_goal, piece_distances
from ._outcome import (
    Outcome,
    centre_past_line,
    classify_flight,
    opening_margin,
    wall_clearance,
    woodwork_distance,
)
from ._scenario import Scenario
from ._world import RIGHT_POST, SIDE_NETTING, WALL, wall_in_plane_distance

# The share of a block's flights whose woodwork is searched among those gathered (the
# contact-free judgement); a block with more near the frame searches all of its flights.
NEAR_SHARE = 8


def may_touch_frame(position_m, velocity_mps, accel_mps2, scenario: Scenario):
    """Whether each flight may come within a ball radius of a post or the bar on its path
    through the goal line (False only where it certainly does not).

    The path ``p + v τ + a τ²/2`` of :func:`~kickopt._outcome.woodwork_distances` stays
    within ``|v| T + |a| T²/2`` of ``p`` for ``|τ| <= T = (w_line + r) / |v_y|``, and the
    distance to a post or the bar (:func:`kickopt._frame.piece_distances`, the distance to a
    convex solid) moves no more than the point does.

    Arguments:
        position_m, velocity_mps, accel_mps2: at the goal-plane crossing, ``(L, 3)``.
        scenario: the goal and ball.

    Returns:
        ``(L,)`` booleans.
    """
    r, d = scenario.ball_radius_m, scenario.line_width_m
    distance = jax.vmap(lambda p: piece_distances(p, scenario.frame))(position_m)
    reach_s = (d + r) / jnp.abs(velocity_mps[:, 1])
    reach = (jnp.linalg.norm(velocity_mps, axis=-1) * reach_s
             + 0.5 * jnp.linalg.norm(accel_mps2, axis=-1) * reach_s * reach_s)
    # 1 mm to spare for rounding; a NaN (no crossing) stays near and is searched.
    return ~(jnp.min(distance, axis=-1) - reach > r + 1e-3)


def touches_frame(position_m, velocity_mps, accel_mps2, scenario: Scenario,
                  searched: Bool[Array, " L"]) -> Bool[Array, " L"]:
    """:func:`kickopt._outcome.woodwork_distance` below the radius, searched only where
    ``searched``: those flights gathered into ``L / NEAR_SHARE`` lanes (all ``L`` when
    there are more)."""
    lanes = position_m.shape[0]
    room = max(1, lanes // NEAR_SHARE)
    r = scenario.ball_radius_m

    def search(p, v, a):
        return jax.vmap(lambda p, v, a: woodwork_distance(p, v, scenario, a) < r)(p, v, a)

    def gathered():
        (where,) = jnp.nonzero(searched, size=room, fill_value=0)
        found = search(position_m[where], velocity_mps[where], accel_mps2[where])
        target = jnp.where(jnp.arange(room) < jnp.sum(searched), where, lanes)
        return jnp.zeros(lanes, bool).at[target].set(found, mode="drop")

    def everywhere():
        return search(position_m, velocity_mps, accel_mps2) & searched

    return jax.lax.cond(jnp.sum(searched) > room, everywhere, gathered)


def clear_of_contacts(position_m, velocity_mps, accel_mps2, t_s, wall_gap_m, wall_state,
                      scenario: Scenario, t_max_s):
    """Whether each flight that crossed the goal plane before any contact also meets
    nothing on its way wholly over the line (False where it may: the whole flight decides).

    On the path ``p + v τ + a τ²/2`` through the line's slab the ball stays clear of the
    posts and bar (:func:`may_touch_frame`); from the plane to ``y = r``, where the whole
    flight is decided, of the ground, the touch lines and the end of the flight; it passes
    the wall (where there is one) a radius and 1 cm clear; and the goal or no goal at the
    plane is the whole flight's at ``y = r`` (inside the goal between the side netting and
    under the roof, :func:`kickopt._frame.inside_goal`), away from where that changes.

    Arguments:
        position_m, velocity_mps, accel_mps2: at the goal-plane crossing, ``(L, 3)``.
        t_s: the crossing's time, ``(L,)``.
        wall_gap_m, wall_state: :func:`~kickopt._outcome.wall_clearance` and the state
            where the wall's plane was crossed (``+inf`` and anything without a wall).
        scenario: the scenario.
        t_max_s: the end of the flight, s.

    Returns:
        ``(clear, inside)``: ``(L,)`` booleans; ``inside``: in the goal at ``y = r``.
    """
    r = scenario.ball_radius_m
    frame = scenario.frame
    spare = 1e-3
    # From the plane to y = r, where the whole flight is decided (a goal, or out of play:
    # later contacts do not change it), each coordinate moves at most |v_i| τ + |a_i| τ²/2.
    past_s = r / jnp.abs(velocity_mps[:, 1])
    move = jnp.abs(velocity_mps) * past_s[:, None] + 0.5 * jnp.abs(accel_mps2) * (
        past_s * past_s)[:, None]
    half, height = 0.5 * scenario.goal_width_m, scenario.goal_height_m
    mouth = (jnp.abs(position_m[:, 0]) < half) & (position_m[:, 2] < height)
    line = jax.vmap(lambda p, v, a: centre_past_line(p, v, r, a))(position_m, velocity_mps,
                                                                  accel_mps2)
    inside = jax.vmap(lambda p: inside_goal(p, frame))(line)
    touch_x = 0.5 * scenario.pitch_width_m + r
    clear = (~may_touch_frame(position_m, velocity_mps, accel_mps2, scenario)
             & (position_m[:, 2] - move[:, 2] > r + spare)
             & (jnp.abs(position_m[:, 0]) + move[:, 0] < touch_x - spare)
             & (t_s + past_s < t_max_s)
             & (mouth == inside)
             # Away from the side netting and the roof at y = r, where the label changes.
             & (jnp.abs(jnp.abs(line[:, 0]) - frame.side_net_x_m) > move[:, 0] + spare)
             & (jnp.abs(line[:, 2] - frame.roof_z_m) > move[:, 2] + spare))
    if scenario.wall is not None:
        # The straight path's least distance to the wall's rectangle is at least the
        # in-plane distance D times |v_n| / |v| (D at the plane crossing).
        v = wall_state[:, 3:6]
        n = scenario.wall.normal
        v_n = jnp.abs(v[:, 0] * n[0] + v[:, 1] * n[1])
        least = (wall_gap_m + r) * v_n / jnp.linalg.norm(v, axis=-1)
        clear = clear & (jnp.isinf(wall_gap_m) | (least > r + 0.01))
    return clear & jnp.isfinite(past_s), inside


def decide(sol, scenario: Scenario, t_max_s=None, whole_flight: bool = True
           ) -> dict[str, Float[Array, " L"]]:
    """A sweep's outputs for a block of flights (:data:`kickopt._sweep.OUTPUTS`).

    Arguments:
        sol: the flights' :class:`~kickopt._lanes.LaneSolution` (the goal plane first, then
            a wall's plane where the scenario has a wall).
        scenario: the scenario.
        t_max_s: the end of the flight, s (default: never reached).
        whole_flight: judge as the whole flight does (static); False: the contact-free
            flight's outcome (:func:`kickopt._outcome.classify`: a goal only as a clean
            entry, the woodwork searched where it can matter), ``whole_flight`` 0.

    Returns:
        ``{"outcome", "margin_m", "crossing_x_m", "crossing_z_m", "flight_time_s",
        "wall_clearance_m", "whole_flight"}``, each ``(L,)``: the numbers
        :func:`~kickopt._flight.flight_from_solution` gives for the contact-free flight
        (with the model's bent path). With ``whole_flight``, ``outcome`` is the whole
        flight's wherever the output ``whole_flight`` is 0 (:func:`clear_of_contacts`:
        the contact-free flight decides it exactly); where it is 1 the flight may meet the
        ground, the frame, the wall or a touch line before it is decided, and its numbers
        are to be replaced by the whole flight's.
    """
    r = scenario.ball_radius_m
    crossed = sol.plane_crossed[:, 0]
    state = jnp.where(crossed[:, None], sol.plane_state[:, 0], sol.end_state)
    position, velocity = state[:, :3], state[:, 3:6]
    accel = jnp.where(crossed[:, None], sol.plane_rate[:, 0, 3:6], 0.0)
    if scenario.wall is not None:
        wall_hit = sol.plane_crossed[:, 1]
        wall_state = jnp.where(wall_hit[:, None], sol.plane_state[:, 1], sol.end_state)
        gap = jax.vmap(lambda p: wall_clearance(p, scenario.wall, r))(wall_state[:, :3])
        gap = jnp.where(wall_hit, gap, jnp.inf)
    else:
        wall_state = state
        gap = jnp.full(crossed.shape, jnp.inf, state.dtype)
    margin = jnp.where(crossed,
                       jax.vmap(lambda x, z: opening_margin(x, z, scenario))(position[:, 0],
                                                                             position[:, 2]),
                       sol.end_state[:, 1])
    if not whole_flight:
        outcome = _contact_free_outcome(crossed, position, velocity, accel, gap, scenario)
        return _outputs(outcome, margin, crossed, position, sol.plane_t_s[:, 0], sol.end_t_s,
                        gap, jnp.zeros_like(crossed))
    t_max = jnp.asarray(jnp.inf if t_max_s is None else t_max_s, state.dtype)
    clear, inside = clear_of_contacts(position, velocity, accel, sol.plane_t_s[:, 0], gap,
                                      wall_state, scenario, t_max)
    clear = crossed & clear
    # The whole flight's label where the contact-free flight decides it: in the goal, or
    # out beside it (the side netting's x) or over it (kickopt._outcome.classify_flight).
    beside = jnp.abs(centre_x_past_line(position, velocity, accel, r)) >= (
        scenario.frame.side_net_x_m)
    outcome = jnp.select([~clear, inside, beside],
                         [Outcome.SHORT, Outcome.GOAL, Outcome.WIDE], Outcome.OVER)
    return _outputs(outcome, margin, crossed, position, sol.plane_t_s[:, 0], sol.end_t_s, gap,
                    ~clear)


def _outputs(outcome, margin, crossed, position, crossing_t_s, end_t_s, gap, whole
             ) -> dict[str, Float[Array, " L"]]:
    """The outputs (:data:`kickopt._sweep.OUTPUTS`) of ``L`` flights, contact-free
    (:func:`decide`) or whole (:func:`whole_outputs`).

    Arguments:
        outcome, margin: each flight's outcome code and margin, m.
        crossed: whether it crossed the goal plane.
        position: the ball centre there (anything where not crossed), ``(L, 3)``.
        crossing_t_s, end_t_s: the time of that crossing and of the flight's end, s: the
            flight time is the first where it crossed, else the second.
        gap: the wall's clearance, m.
        whole: whether the whole flight gives (or is to give) the outputs.

    Returns:
        The outputs, each ``(L,)``.
    """
    nan = jnp.asarray(jnp.nan, position.dtype)
    return {
        "outcome": outcome.astype(jnp.int8),
        "margin_m": margin,
        "crossing_x_m": jnp.where(crossed, position[:, 0], nan),
        "crossing_z_m": jnp.where(crossed, position[:, 2], nan),
        "flight_time_s": jnp.where(crossed, crossing_t_s, end_t_s),
        "wall_clearance_m": gap,
        "whole_flight": whole.astype(jnp.int8),
    }


def _contact_free_outcome(crossed, position, velocity, accel, gap, scenario: Scenario):
    # kickopt._outcome.classify, with the woodwork searched where it can matter.
    half, height = 0.5 * scenario.goal_width_m, scenario.goal_height_m
    mouth = (jnp.abs(position[:, 0]) < half) & (position[:, 2] < height)
    blocked = gap < 0.0
    near = crossed & ~blocked & mouth & may_touch_frame(position, velocity, accel, scenario)
    touches = touches_frame(position, velocity, accel, scenario, near)
    outside_posts = jnp.abs(position[:, 0]) > half
    return jnp.select(
        [blocked, ~crossed, touches & mouth, mouth, outside_posts],
        [Outcome.BLOCKED, Outcome.SHORT, Outcome.WOODWORK, Outcome.GOAL, Outcome.WIDE],
        Outcome.OVER)


def centre_x_past_line(position_m, velocity_mps, accel_mps2, radius_m):
    """x of the ball centre where it reaches ``y = r``, ``(L,)``."""
    return jax.vmap(lambda p, v, a: centre_past_line(p, v, radius_m, a))(
        position_m, velocity_mps, accel_mps2)[:, 0]


class _Judged(NamedTuple):
    contact_surface: Array
    decision: Array
    line_state: Array


def whole_outputs(ends, scenario: Scenario) -> dict[str, Float[Array, " N"]]:
    """A sweep's outputs (:data:`kickopt._sweep.OUTPUTS`) from whole flights'
    :class:`~kickopt._lanes.WholeEnds`: what :func:`kickopt._flight.flight_from_solution`
    gives for them (:func:`~kickopt._outcome.classify_flight` itself for the outcome, the
    same formulas on the same records for the rest).

    Arguments:
        ends: the flights' records, ``N`` flights.
        scenario: the scenario.

    Returns:
        The outputs, each ``(N,)``; ``whole_flight`` 1.
    """
    r = scenario.ball_radius_m
    crossed = ends.plane_found[:, 0]
    state = jnp.where(crossed[:, None], ends.plane_state[:, 0], ends.state)
    position = state[:, :3]
    if scenario.wall is not None:
        wall_state = jnp.where(ends.plane_found[:, 1:2], ends.plane_state[:, 1], ends.state)
        gap = jax.vmap(lambda p: wall_clearance(p, scenario.wall, r))(wall_state[:, :3])
        gap = jnp.where(ends.plane_found[:, 1], gap, jnp.inf)
        # Blocked: the overlap the ball had with the wall's rectangle where it met it.
        blocked_gap = jax.vmap(lambda p: wall_in_plane_distance(scenario.wall, p))(
            jnp.where(ends.met_wall[:, None], ends.wall_point_m, 0.0)) - r
        gap = jnp.where(ends.met_wall, jnp.minimum(blocked_gap, -1e-9), gap)
    else:
        gap = jnp.full(crossed.shape, jnp.inf, state.dtype)
    margin = jnp.where(crossed,
                       jax.vmap(lambda x, z: opening_margin(x, z, scenario))(position[:, 0],
                                                                             position[:, 2]),
                       jnp.minimum(ends.max_y_m, 0.0))
    # classify_flight itself, on what it reads of a Solution: the surfaces met (one code for
    # each kind, which is all it asks of them), the decision and where the line was reached.
    none = jnp.full(crossed.shape, -1)
    surfaces = jnp.stack([jnp.where(ends.met_wall, WALL, none),
                          jnp.where(ends.met_woodwork, RIGHT_POST, none),
                          jnp.where(ends.met_side_netting, SIDE_NETTING, none)], -1)
    zero = jnp.zeros_like(ends.line_x_m)
    line_state = jnp.stack([ends.line_x_m, zero, zero], -1)
    outcome = jax.vmap(lambda c, d, line: classify_flight(
        _Judged(contact_surface=c, decision=d, line_state=line), scenario))(
            surfaces, ends.decision, line_state)
    return _outputs(outcome, margin, crossed, position, ends.plane_t_s[:, 0], ends.t_s, gap,
                    jnp.ones_like(crossed))
