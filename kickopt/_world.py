"""What a flight can meet, as events of the state, and what each event does.

Both integrators integrate the flight from event to event: an event is the first time a
function of the state rises through zero. Each event is then acted on by :func:`act`: an
impulse map (ground, posts, bar), a change of regime (a landing, a skid turning into a
roll), the Law 10 decision, or the end of the flight (stopped, in the net, out of play,
blocked by the wall). Recorded events (the planes, the apex) only note the state.

Events of two kinds:

- *affine*: ``a . state + c`` (planes, the ground, the line, the nets, ...); on a step of
  a polynomial interpolant they are polynomials in the step fraction;
- *pieces*: ``r - distance(centre, solid)`` for the woodwork (:mod:`kickopt._frame`) and the
  wall, a thin rectangle.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from ._arrays import as_array
from ._contacts import (
    ENDED,
    FLIGHT,
    LANDING_SPEED_MPS,
    ROLL,
    SKID,
    bounce,
    contact_slip,
    ground_field,
)
from ._frame import BOX, Frame, Prisms, frame_prisms, inside_goal, prism_distance, prisms_distance
from ._scenario import Wall
from ._surfaces import Surface

# Contact surfaces (the ``surface`` code of each contact).
GROUND, RIGHT_POST, LEFT_POST, BAR, NET, SIDE_NETTING, WALL = range(7)
SURFACE_NAMES = ("ground", "post", "post", "bar", "net", "side-netting", "wall")
PART_NAMES = ("ground", "right post", "left post", "bar", "net", "side netting", "wall")
# How a flight ends (``end_reason``).
T_MAX, STOPPED, IN_NET, OUT_OF_PLAY, CONTACT_LIMIT = range(5)
END_REASONS = ("t-max", "stopped", "in-net", "out-of-play", "contact-limit")
# The Law 10 decision.
UNDECIDED, GOAL_SCORED, OUT = range(3)

# Affine events, in this order, then one per recorded plane.
(E_GROUND, E_SKID_END, E_ROLL_END, E_LINE, E_APEX, E_TOUCH_RIGHT, E_TOUCH_LEFT, E_NET_BACK,
 E_NET_RIGHT, E_NET_LEFT, E_NET_ROOF, E_SIDE_RIGHT, E_SIDE_LEFT, E_DEEPEST) = range(14)
NUM_FIXED_AFFINE = 14
# The deepest point past the line is looked for as an event (v_y through zero) within this
# distance of the line, by integrators without a dense output to search (diffrax), m.
DEEPEST_REACH_M = 1.0
# Side netting met from outside is looked for only within this distance of the line, m (it
# reaches 0.3 m in front of it at most: the post's depth and a ball's radius).
SIDE_NETTING_REACH_M = 0.3
# The flight keeps this many contacts (a static size, so that flights batch); one more ends
# it (``contact-limit``). A ball dropped from 2 m on turf bounces 6 times before it rolls.
MAX_CONTACTS = 8


class World(eqx.Module):
    """Everything a flight can meet, for both integrators.

    Attributes:
        ball_radius_m: the ball's radius.
        gravity_mps2: gravity (for the friction and rolling forces on the ground).
        surface: the ground.
        frame: the goal frame and its net.
        touch_line_x_m: |x| of the touch lines (half the pitch width).
        wall: the free-kick wall, or None.
        max_contacts: contacts recorded per flight (static).
        deepest_events: stop at each local maximum of y near the line, to measure how far
            the ball got past it (static: for integrators that cannot search their steps).
    """

    ball_radius_m: Float[Array, ""] = eqx.field(converter=as_array)
    gravity_mps2: Float[Array, ""] = eqx.field(converter=as_array)
    surface: Surface
    frame: Frame
    touch_line_x_m: Float[Array, ""] = eqx.field(converter=as_array)
    wall: Wall | None = None
    max_contacts: int = eqx.field(static=True, default=MAX_CONTACTS)
    deepest_events: bool = eqx.field(static=True, default=False)

    @property
    def num_pieces(self) -> int:
        """Woodwork pieces (3), plus the wall."""
        return 3 + (self.wall is not None)


class Discrete(NamedTuple):
    """The flight's discrete state: travels beside the continuous state.

    Attributes:
        mode: ``FLIGHT``, ``SKID``, ``ROLL`` or ``ENDED``.
        direction: the skid's slip direction or the roll's direction (x, y).
        decision: ``UNDECIDED``, ``GOAL_SCORED`` or ``OUT``.
        found: recorded planes crossed.
        apex_found: the apex passed.
        count: contacts so far.
        max_y: the largest y the ball centre reached.
    """

    mode: Int[Array, ""]
    direction: Float[Array, "2"]
    decision: Int[Array, ""]
    found: Bool[Array, " P"]
    apex_found: Bool[Array, ""]
    count: Int[Array, ""]
    max_y: Float[Array, ""]


class Logged(NamedTuple):
    """What an event did, logged where it happened (one row per integrator iteration or
    stage; :func:`kickopt._integrate.solution_from_log` reads the flight's record from it).

    Attributes:
        acted: whether an event was acted on.
        event: its index (affine events, then solids).
        t: its time, s.
        state: the state there, before the event acted.
        rate: d(state)/dt there.
        after: the state just after.
        surface: its contact surface code (:data:`SURFACE_NAMES`), -1 if not a contact.
        reason: the end reason (:data:`END_REASONS`) if it ended the flight, else -1.
    """

    acted: Bool[Array, ""]
    event: Int[Array, ""]
    t: Float[Array, ""]
    state: Float[Array, "9"]
    rate: Float[Array, "9"]
    after: Float[Array, "9"]
    surface: Int[Array, ""]
    reason: Int[Array, ""]


def initial_discrete(world: World, y0: Float[Array, "9"], num_planes: int) -> Discrete:
    """The discrete state at launch: in flight, undecided unless the ball starts wholly
    behind the line inside the goal (then it is a goal from the start)."""
    dtype = y0.dtype
    in_goal = (y0[1] >= world.ball_radius_m) & inside_goal(y0[:3], world.frame)
    return Discrete(
        mode=jnp.asarray(FLIGHT), direction=jnp.zeros(2, dtype),
        decision=jnp.where(in_goal, GOAL_SCORED, UNDECIDED),
        found=jnp.zeros(num_planes, bool), apex_found=jnp.asarray(False),
        count=jnp.asarray(0), max_y=y0[1],
    )


def field(model, world: World, state, mode, direction):
    """The flight's vector field in its current regime (one model evaluation)."""
    rate = model.vector_field(0.0, state)
    return ground_field(rate, state, mode, direction, world.ball_radius_m,
                        world.surface.friction, world.surface.rolling_deceleration_mps2,
                        world.gravity_mps2)


def _wall_frame(wall: Wall, point):
    n = wall.normal
    t = jnp.stack([-n[1], n[0]])
    offset = point[:2] - wall.centre_m
    return offset[0] * t[0] + offset[1] * t[1], offset[0] * n[0] + offset[1] * n[1]


def wall_in_plane_distance(wall: Wall, point) -> Float[Array, ""]:
    """Signed distance, in the wall's plane, from the point's projection to the wall's
    rectangle (negative inside it), m."""
    u, _ = _wall_frame(wall, point)
    du = jnp.abs(u) - wall.half_width_m
    dz = jnp.abs(point[2] - 0.5 * wall.height_m) - 0.5 * wall.height_m
    outside = jnp.sqrt(jnp.maximum(du, 0.0) ** 2 + jnp.maximum(dz, 0.0) ** 2 + 1e-30)
    return jnp.where((du <= 0.0) & (dz <= 0.0), jnp.maximum(du, dz), outside)


def world_prisms(world: World) -> Prisms:
    """The solids a flight can meet: right post, left post, bar, then the wall (a rectangle
    of no thickness: a box section of zero depth swept along the wall)."""
    prisms = frame_prisms(world.frame)
    if world.wall is None:
        return prisms
    wall = world.wall
    n = wall.normal.astype(prisms.centre.dtype)
    zero, one = jnp.zeros_like(n[0]), jnp.ones_like(n[0])
    basis = jnp.stack([jnp.stack([n[0], n[1], zero]), jnp.stack([zero, zero, one]),
                       jnp.stack([-n[1], n[0], zero])])
    centre = jnp.stack([wall.centre_m[0], wall.centre_m[1], 0.5 * wall.height_m])
    wall_prism = Prisms(centre=centre, basis=basis,
                        half_section=jnp.stack([zero, 0.5 * wall.height_m]),
                        half_length=wall.half_width_m, kind=jnp.asarray(BOX))
    return jax.tree.map(lambda a, b: jnp.concatenate([a, b[None]]), prisms, wall_prism)


def _ellipses(world: World) -> bool:
    return world.frame.shape == "elliptical"


def piece_values(world: World, points, prisms: Prisms | None = None
                 ) -> tuple[Float[Array, " Q"], Float[Array, "Q 3"]]:
    """``r - distance`` from each point (Q, 3), or one point (3,), to each solid (right
    post, left post, bar, wall), positive in contact, and each solid's outward normal
    there (``prisms``: :func:`world_prisms`, when the caller has them)."""
    prisms = world_prisms(world) if prisms is None else prisms
    points = jnp.broadcast_to(points, prisms.centre.shape)
    distance, normal = prisms_distance(points, prisms, _ellipses(world))
    return world.ball_radius_m - distance, normal


def select_prism(prisms: Prisms, index) -> Prisms:
    """Row ``index`` (traced) of the prisms."""
    pick = jnp.arange(prisms.centre.shape[0]) == index
    return jax.tree.map(
        lambda a: jnp.sum(jnp.where(pick.reshape((-1,) + (1,) * (a.ndim - 1)), a, 0), axis=0),
        prisms)


def piece_value(world: World, index, point, prisms: Prisms | None = None
                ) -> tuple[Float[Array, ""], Float[Array, "3"]]:
    """``r - distance`` to solid number ``index`` (traced) alone, and its outward normal."""
    prisms = world_prisms(world) if prisms is None else prisms
    distance, normal = prism_distance(point, *select_prism(prisms, index),
                                      ellipses=_ellipses(world))
    return world.ball_radius_m - distance, normal


def piece_probe(world: World, p0, p1, prisms: Prisms | None = None) -> Float[Array, " Q"]:
    """Step fraction of each solid's nearest approach on the chord ``p0 -> p1``, seen in its
    cross-section (scaled by its extents: the crossing of the wall's plane)."""
    prisms = world_prisms(world) if prisms is None else prisms
    scale = 1.0 / (prisms.half_section + 1e-3)
    q0 = jnp.einsum("qij,qj->qi", prisms.basis[:, :2], p0[None, :] - prisms.centre) * scale
    dq = jnp.einsum("qij,j->qi", prisms.basis[:, :2], p1 - p0) * scale
    s = -jnp.sum(q0 * dq, axis=1) / (jnp.sum(dq * dq, axis=1) + 1e-30)
    return jnp.clip(s, 0.0, 1.0)


def affine_linear(world: World, planes, direction, y) -> Float[Array, " E"]:
    """The linear part ``a . y`` of every affine event (see :data:`NUM_FIXED_AFFINE`)."""
    r = world.ball_radius_m
    dx, dy = direction[0], direction[1]
    x, yy, z, vx, vy, vz, wx, wy = y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7]
    slip_x, slip_y = vx - r * wy, vy + r * wx
    fixed = jnp.stack([
        -z,  # ground: r - z
        -(dx * slip_x + dy * slip_y),  # the skid's slip through zero
        -(dx * vx + dy * vy),  # the roll's speed through zero
        yy,  # the whole ball over the line: y - r
        -vz,  # apex
        x, -x,  # touch lines
        yy, x, -x, z,  # nets from inside
        -x, x,  # side netting from outside
        -vy,  # the deepest point past the line
    ])
    return jnp.concatenate([fixed, planes[:, :3] @ y[:3]])


def affine_offsets(world: World, planes) -> Float[Array, " E"]:
    """The constant part ``c`` of every affine event."""
    r, f = world.ball_radius_m, world.frame
    zero = jnp.zeros_like(r)
    touch = world.touch_line_x_m + r
    fixed = jnp.stack([
        r, zero, zero, -r, zero, -touch, -touch,
        -(f.net_depth_m - r), -(f.side_net_x_m - r), -(f.side_net_x_m - r), -(f.roof_z_m - r),
        f.side_net_x_m + r, f.side_net_x_m + r, zero,
    ])
    return jnp.concatenate([fixed, -planes[:, 3].astype(r.dtype)])


def affine_active(world: World, d: Discrete, y0) -> Bool[Array, " E"]:
    """Which affine events are looked for on a step that starts at ``y0``."""
    alive = d.mode != ENDED
    near_line = (d.decision == UNDECIDED) & (y0[1] > -SIDE_NETTING_REACH_M)
    # A side-netting event that found no netting leaves the ball where it was: the strict
    # start condition keeps it from firing again at once.
    outside = world.frame.side_net_x_m + world.ball_radius_m + 1e-9
    fixed = jnp.stack([
        d.mode == FLIGHT, d.mode == SKID, d.mode == ROLL,
        d.decision == UNDECIDED,
        (d.mode == FLIGHT) & ~d.apex_found,
        alive, alive,
        d.decision == GOAL_SCORED, d.decision == GOAL_SCORED, d.decision == GOAL_SCORED,
        d.decision == GOAL_SCORED,
        near_line & (y0[0] > outside), near_line & (y0[0] < -outside),
        # (v_y > 0 at the start: a stage that begins at a deepest point does not stop there.)
        jnp.asarray(world.deepest_events) & (y0[1] > -DEEPEST_REACH_M) & (y0[4] > 0.0),
    ])
    return jnp.concatenate([fixed, ~d.found]) & alive


def event_values(world: World, planes, d: Discrete, y) -> Float[Array, " N"]:
    """Every event function at a state (affine events, then the solids), unmasked."""
    affine = affine_linear(world, planes, d.direction, y) + affine_offsets(world, planes)
    return jnp.concatenate([affine, piece_values(world, y[:3])[0]])


def event_active(world: World, planes, d: Discrete, y0) -> Bool[Array, " N"]:
    """Which events are looked for on a stretch of flight that starts in state ``y0``."""
    del planes
    return jnp.concatenate([affine_active(world, d, y0),
                            jnp.full(world.num_pieces, d.mode != ENDED)])


def act(world: World, planes, d: Discrete, event, t, y, rate, normal
        ) -> tuple[Array, Discrete, Logged]:
    """Apply event number ``event`` (affine events, then solids) met at time ``t`` in state
    ``y`` (with ``rate = dy/dt`` there, for recorded events).

    Arguments:
        world: what the flight meets.
        planes: the recorded planes (P, 4).
        d: the discrete state before the event.
        event: the event's index (traced).
        t, y, rate: time, state and its rate at the event.
        normal: the solid's outward normal there, for a solid's event
            (:func:`piece_value`).

    Returns:
        ``(state, discrete, logged)``: the state and discrete state just after the event,
        and what it did (:class:`Logged`).
    """
    num_planes = planes.shape[0]
    num_affine = NUM_FIXED_AFFINE + num_planes
    r = world.ball_radius_m
    frame, surface = world.frame, world.surface
    dtype = y.dtype
    position, velocity, spin = y[:3], y[3:6], y[6:9]
    is_piece = event >= num_affine
    piece = event - num_affine
    is_woodwork = is_piece & (piece < 3)
    is_wall = is_piece & (piece == 3)
    is_ground = event == E_GROUND
    on_ground = (d.mode == SKID) | (d.mode == ROLL)

    # Impacts: the ground, or a post or the bar (normal from the piece's distance function).
    up = jnp.asarray([0.0, 0.0, 1.0], dtype)
    normal = jnp.where(is_ground, up, normal)
    e = jnp.where(is_ground, surface.restitution, frame.restitution)
    mu = jnp.where(is_ground, surface.friction, frame.friction)
    e_x = jnp.where(is_ground, surface.grip_restitution, frame.grip_restitution)
    v_out, w_out = bounce(velocity, spin, normal, r, e, mu, e_x)
    impact = is_ground | is_woodwork
    # A rebound too low to leave the grass, or an impact while on the ground, leaves the
    # ball on the ground: skidding if its contact point slips, else rolling.
    grounded = (is_ground & (v_out[2] < LANDING_SPEED_MPS)) | (is_woodwork & on_ground)
    v_out = jnp.where(grounded, v_out.at[2].set(0.0), v_out)
    slip = contact_slip(v_out, w_out, up, r)[:2]
    # (The floors keep every derivative finite: this runs, masked, at every step.)
    slip_speed = jnp.sqrt(slip[0] * slip[0] + slip[1] * slip[1] + 1e-300)
    speed_h = jnp.sqrt(v_out[0] * v_out[0] + v_out[1] * v_out[1] + 1e-300)
    skids = slip_speed > 1e-9 * (1.0 + speed_h)
    rolling_spin = jnp.stack([-v_out[1] / r, v_out[0] / r, w_out[2]])
    grounded_mode = jnp.where(skids, SKID, ROLL)
    grounded_dir = jnp.where(skids, slip / jnp.where(skids, slip_speed, 1.0),
                             v_out[:2] / jnp.where(speed_h > 0.0, speed_h, 1.0))
    w_out = jnp.where(grounded & ~skids, rolling_spin, w_out)
    # A ball left rolling at no speed has stopped.
    rests = grounded & ~skids & (speed_h <= 1e-9)
    # A ball that meets the ground is on it (z = r exactly): the ground's event function is
    # then exactly zero where the next stretch of flight starts.
    impact_state = jnp.concatenate([position.at[2].set(jnp.where(grounded | is_ground, r,
                                                                 position[2])), v_out, w_out])

    # The skid ends: the ball now rolls (its spin matches its velocity exactly).
    speed_now = jnp.sqrt(velocity[0] * velocity[0] + velocity[1] * velocity[1] + 1e-300)
    roll_state = jnp.concatenate([position, velocity,
                                  jnp.stack([-velocity[1] / r, velocity[0] / r, spin[2]])])
    roll_dir = velocity[:2] / jnp.where(speed_now > 0.0, speed_now, 1.0)
    skid_rests = (event == E_SKID_END) & (speed_now <= 1e-9)

    # The whole ball over the line: a goal inside the goal, else out of play.
    inside = inside_goal(position, frame)
    line = event == E_LINE
    goal_now = line & inside
    # Side netting met from outside (only beside the goal, behind the line).
    side = (event == E_SIDE_RIGHT) | (event == E_SIDE_LEFT)
    side_hit = side & (position[1] >= 0.0) & (position[1] <= frame.net_depth_m) & (
        position[2] <= frame.roof_z_m + r)
    net = (event >= E_NET_BACK) & (event <= E_NET_ROOF)
    touch = (event == E_TOUCH_RIGHT) | (event == E_TOUCH_LEFT)

    stopped = rests | skid_rests | (event == E_ROLL_END) | is_wall
    ends_out = (line & ~inside) | touch | side_hit
    contact = impact | net | side_hit | is_wall
    over_limit = contact & (d.count >= world.max_contacts)
    ends = stopped | ends_out | net | over_limit
    reason = jnp.select([over_limit, net, ends_out, stopped],
                        [CONTACT_LIMIT, IN_NET, OUT_OF_PLAY, STOPPED], T_MAX)

    # The state after the event.
    new = jnp.where(impact & ~over_limit, impact_state, y)
    new = jnp.where((event == E_SKID_END) & ~over_limit, roll_state, new)
    still = jnp.concatenate([position, jnp.zeros(6, dtype)])
    new = jnp.where(stopped | net | side_hit, still, new)
    mode = jnp.where(impact & grounded, grounded_mode, jnp.where(impact, FLIGHT, d.mode))
    mode = jnp.where(event == E_SKID_END, ROLL, mode)
    mode = jnp.where(ends, ENDED, mode)
    direction = jnp.where(impact & grounded, grounded_dir,
                          jnp.where(event == E_SKID_END, roll_dir, d.direction))

    surface_code = jnp.select(
        [is_ground, is_woodwork, (event == E_NET_RIGHT) | (event == E_NET_LEFT) | side_hit,
         net, is_wall],
        [GROUND, RIGHT_POST + jnp.clip(piece, 0, 2), SIDE_NETTING, NET, WALL], GROUND)
    record = contact & ~over_limit
    plane_hit = (event >= NUM_FIXED_AFFINE) & (event < num_affine)
    planes_hit = (jnp.arange(num_planes) == event - NUM_FIXED_AFFINE) & plane_hit
    d = Discrete(
        mode=mode,
        direction=direction,
        decision=jnp.where(goal_now, GOAL_SCORED, jnp.where(line & ~inside, OUT, d.decision)),
        found=d.found | planes_hit,
        apex_found=d.apex_found | (event == E_APEX),
        count=d.count + record,
        max_y=jnp.maximum(d.max_y, position[1]),
    )
    logged = Logged(acted=jnp.asarray(True), event=event, t=t, state=y, rate=rate, after=new,
                    surface=jnp.where(record, surface_code, -1),
                    reason=jnp.where(ends, reason, -1))
    return new, d, logged
