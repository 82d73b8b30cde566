"""Law 10 judgement of a flight: outcome class, signed margin, woodwork and wall checks.

The outcome is decided on the whole integrated flight (:func:`classify_flight`): the
integrators stop the ball at the frame, the net, the wall and the ground, and note where the
ball centre first reaches ``y = r``, inside the goal or not. The clean-entry geometry below
(:func:`opening_margin`, :func:`woodwork_distances`) is what the solver plans for: the whole
ball over the line touching neither post nor bar.
"""

from __future__ import annotations

import enum
import math

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from ._frame import piece_distances
from ._scenario import Scenario, Wall
from ._world import BAR, GOAL_SCORED, OUT, RIGHT_POST, SIDE_NETTING, WALL


class Outcome(enum.IntEnum):
    """How a kick ends (DESIGN.md, Law 10)."""

    GOAL = 0  # whole ball over the whole line, between the posts and under the bar
    WOODWORK = 1  # meets a post or the bar and does not go in
    WIDE = 2  # wholly over the goal line beside the goal (side netting included)
    OVER = 3  # wholly over the goal line over the bar
    SHORT = 4  # never wholly over the goal line (stops, goes out over a touch line, t_max)
    BLOCKED = 5  # meets the wall

    @property
    def label(self) -> str:
        """Lower-case name for output."""
        return self.name.lower()


def opening_margin(
    x_m: Float[Array, ""], z_m: Float[Array, ""], scenario: Scenario
) -> Float[Array, ""]:
    """Signed distance of a goal-plane point inside the clean-entry opening.

    The opening is ``|x| <= W/2 - r, z <= H - r`` (open below: a ball on the ground scores).

    Arguments:
        x_m, z_m: ball-centre crossing point, m.
        scenario: the goal and ball.

    Returns:
        Distance to the opening's edge, positive inside, negative outside, m. Continuous
        everywhere and smooth except where two edges are equally near.
    """
    r = scenario.ball_radius_m
    dx = jnp.abs(x_m) - (0.5 * scenario.goal_width_m - r)
    dz = z_m - (scenario.goal_height_m - r)
    inside = jnp.minimum(-dx, -dz)
    outside = -jnp.sqrt(jnp.maximum(dx, 0.0) ** 2 + jnp.maximum(dz, 0.0) ** 2 + 1e-30)
    return jnp.where((dx <= 0.0) & (dz <= 0.0), inside, outside)


def centre_past_line(
    position_m: Float[Array, "3"],
    velocity_mps: Float[Array, "3"],
    radius_m: Float[Array, ""],
    accel_mps2: Float[Array, "3"] | None = None,
) -> Float[Array, "3"]:
    """Ball centre where it reaches ``y = r`` (the whole ball over the line, Law 10).

    Arguments:
        position_m, velocity_mps: ball centre and velocity where it crosses ``y = 0``.
        radius_m: ball radius, m.
        accel_mps2: acceleration there (default zero), for the path bent across the line.

    Returns:
        The centre on the path ``p + v τ + a τ²/2`` at ``τ = r / v_y``, m.
    """
    accel = jnp.zeros_like(velocity_mps) if accel_mps2 is None else accel_mps2
    tau = radius_m / velocity_mps[1]
    return position_m + tau * velocity_mps + 0.5 * tau * tau * accel


def woodwork_distances(
    position_m: Float[Array, "3"],
    velocity_mps: Float[Array, "3"],
    scenario: Scenario,
    accel_mps2: Float[Array, "3"] | None = None,
) -> Float[Array, ""]:
    """Least distance from the ball centre to each post and the bar while crossing the line.

    The path through the slab ``-w_line - r <= y <= r`` is the second-order expansion about
    the crossing, ``p + v τ + a τ²/2`` with ``τ`` from ``(-w_line - r)/v_y`` to ``r/v_y``:
    a ball that grazes the line travels metres inside that slab, and gravity bends it by
    decimetres there (exact for the vacuum model). The posts and bar are the scenario's
    frame (:func:`kickopt._frame.piece_distances`, round by default). Distance to a convex
    solid is convex along a line and nearly so along this short arc, so a golden-section
    search per piece finds its minimum (to about a micrometre).

    Arguments:
        position_m: ball centre where it crosses ``y = 0``.
        velocity_mps: its velocity there.
        scenario: the goal and ball.
        accel_mps2: its acceleration there (default zero: a straight path).

    Returns:
        The least signed distances (negative inside) to the right post, the left post and
        the bar, m; the ball touches the woodwork where one is below the radius.
    """
    r, d = scenario.ball_radius_m, scenario.line_width_m
    accel = jnp.zeros_like(velocity_mps) if accel_mps2 is None else accel_mps2
    frame = scenario.frame

    def dist(tau):  # tau: (3,) one time offset per piece
        points = position_m + tau[:, None] * velocity_mps + 0.5 * (tau * tau)[:, None] * accel
        return jnp.stack([piece_distances(points[i], frame, only=i) for i in range(3)])

    ratio = 0.5 * (math.sqrt(5.0) - 1.0)
    tau_front, tau_back = (-d - r) / velocity_mps[1], r / velocity_mps[1]
    a = jnp.full((3,), tau_front)
    b = jnp.full((3,), tau_back)
    c, e = b - ratio * (b - a), a + ratio * (b - a)

    def golden_step(_, carry):
        a, b, c, e, fc, fe = carry
        left = fc < fe
        a, b = jnp.where(left, a, c), jnp.where(left, e, b)
        c, e = jnp.where(left, b - ratio * (b - a), e), jnp.where(left, c, a + ratio * (b - a))
        new = dist(jnp.where(left, c, e))
        return a, b, c, e, jnp.where(left, new, fe), jnp.where(left, fc, new)

    # A loop, not an unrolled Python for: it keeps the compiled program (and compile time) small.
    *_, fc, fe = jax.lax.fori_loop(0, 30, golden_step, (a, b, c, e, dist(c), dist(e)))
    ends = jnp.minimum(dist(jnp.full((3,), tau_front)), dist(jnp.full((3,), tau_back)))
    return jnp.minimum(jnp.minimum(fc, fe), ends)


def woodwork_distance(
    position_m: Float[Array, "3"],
    velocity_mps: Float[Array, "3"],
    scenario: Scenario,
    accel_mps2: Float[Array, "3"] | None = None,
) -> Float[Array, ""]:
    """Least distance from the ball centre to the posts and bar while crossing the line.

    The least of :func:`woodwork_distances`.

    Arguments:
        position_m: ball centre where it crosses ``y = 0``.
        velocity_mps: its velocity there.
        scenario: the goal and ball.
        accel_mps2: its acceleration there (default zero: a straight path).

    Returns:
        The least distance, m; the ball touches the woodwork where it is below the radius.
    """
    return jnp.min(woodwork_distances(position_m, velocity_mps, scenario, accel_mps2))


def wall_clearance(position_m: Float[Array, 3], wall: Wall, radius_m) -> Float[Array, ""]:
    """Gap between the ball's surface and the wall where the ball centre crosses its plane.

    Arguments:
        position_m: ball centre on the wall's plane, m.
        wall: the wall.
        radius_m: ball radius, m.

    Returns:
        Signed gap, m: negative when the ball hits the wall.
    """
    tangent = jnp.stack([-wall.normal[1], wall.normal[0]])
    u = jnp.dot(position_m[:2] - wall.centre_m, tangent)
    du = jnp.abs(u) - wall.half_width_m
    dz = jnp.abs(position_m[2] - 0.5 * wall.height_m) - 0.5 * wall.height_m
    outside = jnp.sqrt(jnp.maximum(du, 0.0) ** 2 + jnp.maximum(dz, 0.0) ** 2 + 1e-30)
    inside = jnp.maximum(du, dz)
    return jnp.where((du <= 0.0) & (dz <= 0.0), inside, outside) - radius_m


def classify_flight(sol, scenario: Scenario) -> Int[Array, ""]:
    """The :class:`Outcome` of a whole flight (a :class:`kickopt.Solution` with contacts).

    In order: the wall met before any woodwork (blocked); the whole ball behind the line
    inside the goal at any time, in off the frame or the ground included (goal); the frame
    met (woodwork: a ball off the post or the bar that comes back into the wall's back, which
    ends its flight, hit the woodwork first); the side netting met from outside, or the whole
    ball over the line beside the goal (wide); over it, above the bar (over); else never
    wholly over the line (short).

    Arguments:
        sol: the integrator's solution, integrated with the scenario's world.
        scenario: the scenario.

    Returns:
        Integer outcome code.
    """
    surfaces = sol.contact_surface
    woodwork = jnp.any((surfaces >= RIGHT_POST) & (surfaces <= BAR))
    # The wall stops the ball (kickopt._world), so it is the flight's last contact: any
    # woodwork met came before it.
    blocked = jnp.any(surfaces == WALL) & ~woodwork
    side_netting = jnp.any(surfaces == SIDE_NETTING)
    out = sol.decision == OUT
    line = jnp.where(out, sol.line_state[:3], 0.0)
    beside = jnp.abs(line[0]) >= scenario.frame.side_net_x_m
    return jnp.select(
        [blocked, sol.decision == GOAL_SCORED, woodwork, side_netting | (out & beside), out],
        [Outcome.BLOCKED, Outcome.GOAL, Outcome.WOODWORK, Outcome.WIDE, Outcome.OVER],
        Outcome.SHORT,
    )


def classify(
    crossed: Bool[Array, ""],
    position_m: Float[Array, 3],
    velocity_mps: Float[Array, 3],
    wall_gap_m: Float[Array, ""],
    scenario: Scenario,
    accel_mps2: Float[Array, "3"] | None = None,
) -> Int[Array, ""]:
    """The :class:`Outcome` of a contact-free flight (one that ends at its first ground
    contact: what the solver plans on and the batched evaluations use), from its goal-plane
    crossing: a goal where its path through the line stays clear of the frame.

    Arguments:
        crossed: whether the ball centre crossed the goal plane ``y = 0`` before landing.
        position_m, velocity_mps: ball centre and velocity at that crossing.
        wall_gap_m: :func:`wall_clearance` (``+inf`` without a wall or wall crossing).
        scenario: the goal and ball.
        accel_mps2: acceleration at the crossing (default zero), for the path past the line.

    Returns:
        Integer outcome code.
    """
    r = scenario.ball_radius_m
    half, height = 0.5 * scenario.goal_width_m, scenario.goal_height_m
    # The frame lies on the line (y <= 0): a centre that crosses y = 0 inside the mouth and
    # whose path through the line's slab stays a radius clear of posts and bar has passed
    # wholly over the line between the posts and under the bar (Law 10), wherever it drifts
    # behind the line. Judged at the crossing itself, not at an expansion to y = r, which for
    # grazing paths (v_y -> 0) lands anywhere.
    mouth = (jnp.abs(position_m[0]) < half) & (position_m[2] < height)
    touches = woodwork_distance(position_m, velocity_mps, scenario, accel_mps2) < r
    outside_posts = jnp.abs(position_m[0]) > half
    return jnp.select(
        [wall_gap_m < 0.0, ~crossed, touches & mouth, mouth, outside_posts],
        [Outcome.BLOCKED, Outcome.SHORT, Outcome.WOODWORK, Outcome.GOAL, Outcome.WIDE],
        Outcome.OVER,
    )
