"""The goal frame, defined once: posts, crossbar, net and side netting as solid shapes.

Law 1 (IFAB 2024/25): the posts and the crossbar have the same width and depth, at most
12 cm, and the same shape: square, rectangular, round, elliptical (or a combination). Their
inner faces are ``W`` apart and the crossbar's underside is ``H`` above the ground; the goal
line is as wide as the posts, and the posts stand on it, so a post occupies
``-depth <= y <= 0`` (the line's rear edge is ``y = 0``, DESIGN.md).

Everything that needs the frame's geometry (the flight's contacts, the Law 10 decision, the
solver's clean-entry constraint, pictures) takes it from :class:`Frame`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from ._arrays import as_array

SHAPES = ("round", "square", "rectangular", "elliptical")

# The ball on painted aluminium or steel: FIFA Quality Programme for Footballs, rebound test
# (ball dropped from 2 m onto a steel plate, 6.25 m/s at impact): FIFA Quality balls rebound
# 115-165 cm, i.e. a coefficient of restitution sqrt(h'/h) of 0.76-0.91; the frame default
# is the centre of that range (140 cm: 0.84). It is a low-speed figure: shots meet the
# frame faster, and a ball's restitution falls with impact speed, so it bounds the
# rebound from above.
FRAME_RESTITUTION = math.sqrt(1.40 / 2.0)
FRAME_RESTITUTION_RANGE = (math.sqrt(1.15 / 2.0), math.sqrt(1.65 / 2.0))
# Sliding friction of a ball's cover: 0.37-0.62 measured for nine match balls (Hasan, Subic,
# Ujihashi et al., "The coefficient of friction of soccer balls", Proceedings 49 (2020) 92,
# ISEA 2020, against leather); the frame default is the middle of that range. No measurement
# of a ball on a painted post is known to us.
FRAME_FRICTION = 0.5
FRAME_FRICTION_RANGE = (0.37, 0.62)
# Tangential restitution at grip (Cross, Am. J. Phys. 70 (2002) 482: e_x = -u'/u of the
# contact point): 0 means the ball leaves the surface with its contact point at rest.
FRAME_GRIP_RESTITUTION = 0.0

# Net depth behind the goal line, m. Futsal Law 1 (2023/24): at least 80 cm at the top and
# 100 cm at ground level; the box net is taken 1.0 m deep. The football Laws do not set it:
# 2.0 m is the common depth of a box net on full-size goals (a modelling choice).
NET_DEPTH_M = {"football": 2.0, "futsal": 1.0}


class Frame(eqx.Module):
    """A goal frame: posts and crossbar of one cross-section shape, and a box net.

    Attributes:
        shape: ``"round"`` (a circle of diameter ``width_m``), ``"square"``,
            ``"rectangular"`` or ``"elliptical"`` (axes ``width_m`` by ``depth_m``).
        goal_width_m: distance between the posts' inner faces, ``W``.
        goal_height_m: height of the crossbar's underside, ``H``.
        width_m: extent of a post along x, and of the bar along z (the face a player on
            the pitch sees), m.
        depth_m: extent of posts and bar along y (front to back), m.
        net_depth_m: distance of the back net behind the line's rear edge, m.
        restitution, friction, grip_restitution: the ball on the frame (see
            :func:`kickopt._contacts.bounce`).
    """

    shape: str = eqx.field(static=True)
    goal_width_m: Float[Array, ""] = eqx.field(converter=as_array)
    goal_height_m: Float[Array, ""] = eqx.field(converter=as_array)
    width_m: Float[Array, ""] = eqx.field(converter=as_array)
    depth_m: Float[Array, ""] = eqx.field(converter=as_array)
    net_depth_m: Float[Array, ""] = eqx.field(converter=as_array)
    restitution: Float[Array, ""] = eqx.field(converter=as_array, default=FRAME_RESTITUTION)
    friction: Float[Array, ""] = eqx.field(converter=as_array, default=FRAME_FRICTION)
    grip_restitution: Float[Array, ""] = eqx.field(converter=as_array,
                                                   default=FRAME_GRIP_RESTITUTION)

    def __check_init__(self):
        if self.shape not in SHAPES:
            raise ValueError(f"goal frame shape {self.shape!r}: valid shapes are "
                             f"{', '.join(SHAPES)}")

    @property
    def side_net_x_m(self):
        """|x| of the side netting, hung from the posts' centre lines."""
        return 0.5 * self.goal_width_m + 0.5 * self.width_m

    @property
    def roof_z_m(self):
        """Height of the net's roof, level with the top of the bar."""
        return self.goal_height_m + self.width_m


class Prisms(NamedTuple):
    """Solids as prisms: a 2-D cross-section swept along an axis, batched on a leading axis.

    Attributes:
        centre: the middle of each prism, m.
        basis: rows ``(u, v, axis)``: the cross-section's two directions and the axis.
        half_section: half-extents of the cross-section along ``u`` and ``v`` (a circle's
            radius twice for round sections), m.
        half_length: half the prism's length along its axis, m.
        kind: cross-section outline, :data:`ROUND`, :data:`BOX` or :data:`ELLIPSE`.
    """

    centre: Float[Array, "Q 3"]
    basis: Float[Array, "Q 3 3"]
    half_section: Float[Array, "Q 2"]
    half_length: Float[Array, " Q"]
    kind: Int[Array, " Q"]


ROUND, BOX, ELLIPSE = 0, 1, 2
_KIND = {"round": ROUND, "square": BOX, "rectangular": BOX, "elliptical": ELLIPSE}


def _ellipse_nearest(p, a, b):
    # The nearest point (a cos s, b sin s) of an ellipse to p (first quadrant), by Newton on
    # the parameter s from the point's scaled angle: a few iterations reach round-off from
    # outside, where contacts are.
    s = jnp.arctan2(a * p[1], b * p[0])

    def newton(_, s):
        c, n = jnp.cos(s), jnp.sin(s)
        e = jnp.stack([a * c, b * n])
        de = jnp.stack([-a * n, b * c])
        f = jnp.dot(e - p, de)
        df = jnp.dot(de, de) - jnp.dot(e - p, e)
        return jnp.clip(s - f / jnp.where(df == 0.0, 1.0, df), 0.0, 0.5 * jnp.pi)

    s = jax.lax.fori_loop(0, 5, newton, s)
    return jnp.stack([a * jnp.cos(s), b * jnp.sin(s)])


def prism_distance(point, centre, basis, half_section, half_length, kind,
                   ellipses: bool = False):
    """Signed distance from a point to one prism, and its gradient (the outward normal of
    the nearest surface point).

    Arguments:
        point: the point, m.
        centre, basis, half_section, half_length, kind: the prism (one row of
            :class:`Prisms`).
        ellipses: also handle elliptical sections (static: an iteration the other shapes do
            not need).

    Returns:
        ``(distance, gradient)``: negative inside.
    """
    local = basis @ (point - centre)
    q, t = local[:2], local[2]
    sign = jnp.where(q >= 0.0, 1.0, -1.0)
    a, b = half_section[0], half_section[1]
    # Circle.
    norm = jnp.sqrt(jnp.sum(q * q) + 1e-30)
    d_round, g_round = norm - a, q / norm
    # Box.
    gap = jnp.abs(q) - half_section
    out = jnp.maximum(gap, 0.0)
    out_norm = jnp.sqrt(jnp.sum(out * out) + 1e-30)
    inside = jnp.all(gap <= 0.0)
    first = gap[0] >= gap[1]
    d_box = jnp.where(inside, jnp.max(gap), out_norm)
    g_box = sign * jnp.where(inside, jnp.stack([first, ~first]).astype(q.dtype), out / out_norm)
    d2 = jnp.where(kind == ROUND, d_round, d_box)
    g2 = jnp.where(kind == ROUND, g_round, g_box)
    if ellipses:
        p = jnp.abs(q)
        e = _ellipse_nearest(p, a, b)
        dist = jnp.sqrt(jnp.sum((p - e) ** 2) + 1e-30)
        within = (p[0] / a) ** 2 + (p[1] / b) ** 2 < 1.0
        d_ell = jnp.where(within, -dist, dist)
        g_ell = sign * jnp.where(within, -1.0, 1.0) * (p - e) / dist
        d2 = jnp.where(kind == ELLIPSE, d_ell, d2)
        g2 = jnp.where(kind == ELLIPSE, g_ell, g2)
    along = jnp.abs(t) - half_length
    t_sign = jnp.where(t >= 0.0, 1.0, -1.0)
    s_out, a_out = jnp.maximum(d2, 0.0), jnp.maximum(along, 0.0)
    corner = jnp.sqrt(s_out * s_out + a_out * a_out + 1e-30)
    solid = (d2 <= 0.0) & (along <= 0.0)
    distance = jnp.where(solid, jnp.maximum(d2, along), corner)
    weight_s = jnp.where(solid, (d2 >= along).astype(q.dtype), s_out / corner)
    weight_a = jnp.where(solid, (d2 < along).astype(q.dtype), a_out / corner)
    gradient = (weight_s * g2[0]) * basis[0] + (weight_s * g2[1]) * basis[1] + (
        weight_a * t_sign) * basis[2]
    return distance, gradient


def frame_prisms(frame: Frame) -> Prisms:
    """The woodwork as prisms: right post, left post, crossbar."""
    half, height = 0.5 * frame.goal_width_m, frame.goal_height_m
    w, d = frame.width_m, frame.depth_m
    dtype = jnp.asarray(half).dtype
    post_z = 0.5 * (height + w)
    zero = jnp.zeros_like(half)
    centre = jnp.stack([
        jnp.stack([half + 0.5 * w, -0.5 * d, post_z]),
        jnp.stack([-half - 0.5 * w, -0.5 * d, post_z]),
        jnp.stack([zero, -0.5 * d, height + 0.5 * w]),
    ])
    # Posts: section (x, y) along z; the bar: section (z, y) along x. The first section
    # direction is the face a player on the pitch sees (the frame's width).
    post = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    bar = np.array([[0, 0, 1.0], [0, 1.0, 0], [1.0, 0, 0]])
    basis = jnp.asarray(np.stack([post, post, bar]), dtype)
    section = jnp.stack([0.5 * w, 0.5 * d])
    return Prisms(
        centre=centre,
        basis=basis,
        half_section=jnp.stack([section, section, section]),
        half_length=jnp.stack([post_z, post_z, half + w]),
        kind=jnp.full(3, _KIND[frame.shape]),
    )


def prisms_distance(points, prisms: Prisms, ellipses: bool = False):
    """:func:`prism_distance` of each point (Q, 3) to its own prism (one vectorised copy)."""
    return jax.vmap(lambda p, c, b, h, length, k: prism_distance(p, c, b, h, length, k,
                                                                 ellipses))(
        points, *prisms)


def piece_distances(point_m: Float[Array, "3"], frame: Frame, only: int | None = None
                    ) -> Float[Array, "3"]:
    """Signed distance from a point to each piece of woodwork (right post, left post, bar).

    Arguments:
        point_m: the point (the ball centre), m.
        frame: the goal frame.
        only: one piece's index (static), for its distance alone.

    Returns:
        Distances, m (a scalar with ``only``): negative inside a piece; the ball touches a
        piece where its distance is at most the ball's radius.
    """
    prisms = frame_prisms(frame)
    ellipses = frame.shape == "elliptical"
    if only is not None:
        row = jax.tree.map(lambda a: a[only], prisms)
        return prism_distance(point_m, *row, ellipses)[0]
    points = jnp.broadcast_to(point_m, (3, 3))
    return prisms_distance(points, prisms, ellipses)[0]


def path_piece_distances(position_m, velocity_mps, accel_mps2, tau_front, tau_back,
                         frame: Frame) -> Float[Array, "3"]:
    """Least distance to each piece of woodwork along the path ``p + v τ + a τ²/2``,
    ``tau_front <= τ <= tau_back``, without a search (smooth in its inputs: for Jacobians).

    On a straight path the least distance to a prism is reached at an end of the path, or
    where it passes closest to the prism's axis (a round section), or to one of its edges
    (a box: the corners of the section, seen along the axis); those times are found on the
    straight path and the distance is evaluated exactly there on the bent one. All three
    pieces are one batched computation: one copy in the compiled program.

    Arguments:
        position_m, velocity_mps, accel_mps2: the path's expansion point, velocity and
            acceleration.
        tau_front, tau_back: its ends (time offsets), s.
        frame: the goal frame.

    Returns:
        The least distances (negative inside) to the right post, the left post and the bar.
    """
    prisms = frame_prisms(frame)
    ellipses = frame.shape == "elliptical"
    corners = np.array([[0.0, 0.0], [1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])

    def one(centre, basis, half_section, half_length, kind):
        # The path seen in the section plane; its closest approach to each candidate point
        # (the centre, and the section's corners for boxes).
        q0 = basis[:2] @ (position_m - centre)
        dq = basis[:2] @ velocity_mps
        points = jnp.asarray(corners, q0.dtype) * half_section[None, :]
        tau = jnp.clip(((points - q0[None, :]) @ dq) / (dq @ dq + 1e-12), tau_front, tau_back)
        tau = jnp.concatenate([jnp.stack([tau_front, tau_back]), tau])
        path = (position_m[None, :] + tau[:, None] * velocity_mps[None, :]
                + 0.5 * (tau * tau)[:, None] * accel_mps2[None, :])
        d = jax.vmap(lambda p: prism_distance(p, centre, basis, half_section, half_length,
                                              kind, ellipses)[0])(path)
        return jnp.min(d)

    return jax.vmap(one)(*prisms)


def inside_goal(point_m: Float[Array, "3"], frame: Frame):
    """Whether a ball centre behind the line is inside the goal (between the side netting,
    under the roof), rather than beside or over it."""
    return (jnp.abs(point_m[0]) < frame.side_net_x_m) & (point_m[2] < frame.roof_z_m)


def frame_for(preset_name: str, goal, shape: str = "round", **kwargs) -> Frame:
    """The frame of a preset's goal.

    Arguments:
        preset_name: ``"football"`` or ``"futsal"`` (for the net depth).
        goal: the preset's :class:`kickopt.Goal`.
        shape: cross-section shape (:data:`SHAPES`); round and square use ``line_width``
            for both extents.
        **kwargs: other :class:`Frame` fields (``depth_m``, ``restitution``, ...).

    Returns:
        The :class:`Frame`.
    """
    kwargs.setdefault("depth_m", goal.line_width_m)
    kwargs.setdefault("width_m", goal.line_width_m)
    kwargs.setdefault("net_depth_m", NET_DEPTH_M.get(preset_name, 2.0))
    if shape in ("round", "square") and not np.isclose(float(kwargs["depth_m"]),
                                                      float(kwargs["width_m"])):
        raise ValueError(f"a {shape} frame has equal width and depth; use rectangular or "
                         "elliptical for different ones")
    for key in ("width_m", "depth_m"):
        if not 0.0 < float(kwargs[key]) <= 0.12 + 1e-12:
            raise ValueError(f"goal frame {key[:-2]} {float(kwargs[key])} m outside (0, 0.12] m "
                             "(Law 1)")
    return Frame(shape=shape, goal_width_m=goal.width_m, goal_height_m=goal.height_m,
                 **kwargs)
