"""Law 10 at the goal plane for many flights at once, as a sweep records it.

The judgement is :func:`kickopt._flight.flight_from_solution`'s for a contact-free flight
(``whole_flight=False``, what batched evaluations use: a goal where the path through the line
clears the frame; the
same functions of :mod:`kickopt._outcome`, in the same order), on a block of flights side by
side. Its costly
part is the woodwork check, a golden-section search along the path through the goal line
per post and bar (:func:`kickopt._outcome.woodwork_distances`): it runs only on the flights
that pass within reach of the frame, gathered together, since the distance to a post or the
bar changes along the path no faster than the path moves (a lower bound that decides the
rest exactly).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from ._frame import piece_distances
from ._outcome import Outcome, opening_margin, wall_clearance, woodwork_distance
from ._scenario import Scenario

# The share of a block's flights whose woodwork is searched among those gathered; a block
# with more near the frame searches all of its flights.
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


def decide(sol, scenario: Scenario) -> dict[str, Float[Array, " L"]]:
    """A sweep's outputs for a block of flights (:data:`kickopt._sweep.OUTPUTS`).

    Arguments:
        sol: the flights' :class:`~kickopt._lanes.LaneSolution` (the goal plane first, then
            a wall's plane where the scenario has a wall).
        scenario: the scenario.

    Returns:
        ``{"outcome", "margin_m", "crossing_x_m", "crossing_z_m", "flight_time_s",
        "wall_clearance_m"}``, each ``(L,)``: the numbers
        :func:`~kickopt._flight.flight_from_solution` gives (with the model's bent path).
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
        gap = jnp.full(crossed.shape, jnp.inf, state.dtype)
    margin = jnp.where(crossed,
                       jax.vmap(lambda x, z: opening_margin(x, z, scenario))(position[:, 0],
                                                                             position[:, 2]),
                       sol.end_state[:, 1])
    # kickopt._outcome.classify, with the woodwork searched where it can matter.
    half, height = 0.5 * scenario.goal_width_m, scenario.goal_height_m
    mouth = (jnp.abs(position[:, 0]) < half) & (position[:, 2] < height)
    blocked = gap < 0.0
    near = crossed & ~blocked & mouth & may_touch_frame(position, velocity, accel, scenario)
    touches = touches_frame(position, velocity, accel, scenario, near)
    outside_posts = jnp.abs(position[:, 0]) > half
    outcome = jnp.select(
        [blocked, ~crossed, touches & mouth, mouth, outside_posts],
        [Outcome.BLOCKED, Outcome.SHORT, Outcome.WOODWORK, Outcome.GOAL, Outcome.WIDE],
        Outcome.OVER)
    nan = jnp.asarray(jnp.nan, state.dtype)
    return {
        "outcome": outcome.astype(jnp.int8),
        "margin_m": margin,
        "crossing_x_m": jnp.where(crossed, position[:, 0], nan),
        "crossing_z_m": jnp.where(crossed, position[:, 2], nan),
        "flight_time_s": jnp.where(crossed, sol.plane_t_s[:, 0], sol.end_t_s),
        "wall_clearance_m": gap,
    }
