"""Clean entry (Law 10 with room to spare): how far a crossing stays from the frame.

A clean goal is one whose whole ball passes the line touching neither post nor bar, which is
what the solvers plan for. The measures here follow the path across the line from the
goal-plane crossing, ``p + v τ + a τ²/2`` (as :func:`kickopt._outcome.classify` does), and
come in three forms: exact (:func:`entry_margin`, a golden-section search per box), for the
search's Jacobians (:func:`search_entry_rooms`, closed-form candidate points) and smoothed
(:func:`smooth_entry_margin`, a soft minimum whose kinks do not stall quasi-Newton steps).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._frame import path_piece_distances
from ._outcome import centre_past_line, woodwork_distances
from ._scenario import Scenario

# Temperature of the search's soft minimum over the frame's edges, m.
SOFTMIN_M = 0.001


def entry_margin(
    position_m: Float[Array, "3"],
    velocity_mps: Float[Array, "3"],
    scenario: Scenario,
    accel_mps2: Float[Array, "3"] | None = None,
) -> Float[Array, ""]:
    """How cleanly a crossing enters: the least room between the ball and the frame, m.

    The smaller of the clean-entry opening margin where the centre reaches ``y = r`` (the
    whole ball over the line) and the woodwork distance minus the radius, both on the path
    :func:`kickopt._outcome.classify` follows (``p + v τ + a τ²/2`` about the crossing).
    Positive: a clean goal with that much room; negative: the ball clips a post or the bar,
    or is wide or over.

    Arguments:
        position_m, velocity_mps: ball centre and velocity where it crosses ``y = 0``.
        scenario: the goal and ball.
        accel_mps2: acceleration there (default zero).

    Returns:
        The margin, m.
    """
    return jnp.min(entry_rooms(position_m, velocity_mps, scenario, accel_mps2))


def entry_rooms(position_m, velocity_mps, scenario, accel_mps2=None):
    """Room to each edge of the opening behind the line (2) and to each post and the bar."""
    r = scenario.ball_radius_m
    velocity = _forward(velocity_mps)
    accel = jnp.zeros_like(velocity_mps) if accel_mps2 is None else accel_mps2
    return jnp.concatenate([opening_rooms(position_m, velocity, scenario, accel),
                            woodwork_distances(position_m, velocity, scenario, accel) - r])


def _forward(velocity_mps):
    # The entry geometry divides by v_y: keep it positive where there is no crossing.
    return velocity_mps.at[1].set(jnp.maximum(velocity_mps[1], 1e-3))


def opening_rooms(position_m, velocity_mps, scenario, accel_mps2):
    """Room to the post line and under the bar where the whole ball is over the line, m."""
    r = scenario.ball_radius_m
    behind = centre_past_line(position_m, velocity_mps, r, accel_mps2)
    # |x| smoothed at the centre line, where no edge is near.
    abs_x = jnp.sqrt(behind[0] ** 2 + 1e-6)
    return jnp.stack([0.5 * scenario.goal_width_m - r - abs_x,
                      scenario.goal_height_m - r - behind[2]])


def search_entry_rooms(position_m, velocity_mps, scenario, accel_mps2):
    """:func:`entry_rooms` without the golden-section search, for the solver's Jacobians
    (:func:`kickopt._frame.path_piece_distances`: the frame's own shapes, closed-form
    candidate points)."""
    r, d = scenario.ball_radius_m, scenario.line_width_m
    velocity = _forward(velocity_mps)
    vy = velocity[1]
    rooms = path_piece_distances(position_m, velocity, accel_mps2, (-d - r) / vy, r / vy,
                                 scenario.frame)
    return jnp.concatenate([opening_rooms(position_m, velocity, scenario, accel_mps2),
                            rooms - r])


def smooth_entry_margin(position_m, velocity_mps, scenario, accel_mps2):
    """A smooth lower bound of the entry margin (within ``SOFTMIN_M log 5``) for search.

    The hard minimum's kinks, where the nearest edge changes, would stall the quasi-Newton
    steps.
    """
    room = search_entry_rooms(position_m, velocity_mps, scenario, accel_mps2)
    return -SOFTMIN_M * jax.nn.logsumexp(-room / SOFTMIN_M)
