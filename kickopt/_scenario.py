"""Set-piece scenarios in the pitch frame: where the ball is, the goal, the ground, the wall."""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._arrays import as_array
from ._frame import Frame, frame_for, piece_distances
from ._presets import FOOTBALL, FUTSAL, Preset, get_preset
from ._surfaces import Surface, default_surface

# Law 13 (and Law 17 for corners): opponents stand at least 9.15 m (10 yd) from the ball.
WALL_DISTANCE_M = 9.15
# Width one player takes in a wall (shoulders plus gap); a modelling choice, not a law.
WALL_PLAYER_WIDTH_M = 0.5
# A standing wall of professional players (average height about 1.83 m); jumping walls
# reach 2.2 m or more: set the height explicitly for those.
WALL_HEIGHT_M = 1.85

SCENARIOS = ("corner", "free-kick", "penalty", "futsal-penalty", "futsal-second-penalty")


class Wall(eqx.Module):
    """A defensive wall: a vertical rectangle across the line ball -> goal centre.

    Attributes:
        centre_m: centre of its foot on the ground (x, y), m.
        normal: unit horizontal vector from the ball towards the goal centre.
        half_width_m: half its width, m.
        height_m: its height, m.
    """

    centre_m: Float[Array, 2] = eqx.field(converter=as_array)
    normal: Float[Array, 2] = eqx.field(converter=as_array)
    half_width_m: Float[Array, ""] = eqx.field(converter=as_array)
    height_m: Float[Array, ""] = eqx.field(converter=as_array)


class Scenario(eqx.Module):
    """Where and what is kicked, at which goal, on what ground.

    Attributes:
        name: scenario name (for output).
        preset: the sport (ball and goal).
        ball_position_m: ball centre at launch in the pitch frame, m.
        ball_radius_m: ball radius (ground contact, Law 10 checks), m.
        frame: the goal frame (posts, bar, net): :class:`kickopt._frame.Frame`.
        surface: the ground: :class:`kickopt._surfaces.Surface`.
        pitch_width_m: distance between the touch lines, m.
        wall: the defensive wall, or None.
    """

    name: str = eqx.field(static=True)
    preset: str = eqx.field(static=True)
    ball_position_m: Float[Array, 3] = eqx.field(converter=as_array)
    ball_radius_m: Float[Array, ""] = eqx.field(converter=as_array)
    frame: Frame
    surface: Surface
    pitch_width_m: Float[Array, ""] = eqx.field(converter=as_array)
    wall: Wall | None = None

    @property
    def goal_width_m(self) -> Float[Array, ""]:
        """Distance between the posts' inner faces, m."""
        return self.frame.goal_width_m

    @property
    def goal_height_m(self) -> Float[Array, ""]:
        """Height of the crossbar's underside, m."""
        return self.frame.goal_height_m

    @property
    def line_width_m(self) -> Float[Array, ""]:
        """Width of the goal line (Law 1: that of the posts), m."""
        return self.frame.width_m

    @property
    def planes(self) -> Float[Array, "P 4"]:
        """Event planes: the goal plane y = 0, then the wall's plane if there is one."""
        rows = [jnp.array([0.0, 1.0, 0.0, 0.0])]
        if self.wall is not None:
            n = self.wall.normal
            offset = jnp.dot(n, self.wall.centre_m)
            rows.append(jnp.stack([n[0], n[1], jnp.zeros_like(n[0]), offset]))
        return jnp.stack(rows)


# A ball held or bouncing before the kick (a volley, a drop kick) is under a few metres up.
BALL_HEIGHT_MAX_M = 10.0


def program_key(scenario: Scenario) -> Scenario:
    """The scenario without its names (its own, its preset's, its surface's): what a compiled
    program depends on is its numbers and structure, so corners, penalties and futsal kicks
    on any surface then share one program (the names are static: each new one would
    compile anew)."""
    import dataclasses

    return dataclasses.replace(scenario, name="", preset="",
                               surface=dataclasses.replace(scenario.surface, name=""))


def _position(preset: Preset, position_m, frame: Frame, pitch_width_m: float) -> list[float]:
    x, y, *rest = (float(v) for v in position_m)
    r = preset.ball.radius_m
    z = rest[0] if rest else r
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ValueError(f"ball position {position_m} is not finite")
    if z < r - 1e-12:
        raise ValueError(f"ball centre height z = {z} m is below the ball radius {r} m")
    if z > BALL_HEIGHT_MAX_M:
        raise ValueError(f"ball centre height z = {z:g} m is above {BALL_HEIGHT_MAX_M:g} m")
    # Law 1's largest pitch: a ball beyond it is no kick the tool can judge.
    half_max, length = 0.5 * preset.max_pitch_width_m, preset.max_pitch_length_m
    if abs(x) > half_max or y < -length:
        raise ValueError(f"ball position ({x:g}, {y:g}) m is off the largest {preset.name} "
                         f"pitch Law 1 allows (|x| <= {half_max:g} m, y >= -{length:g} m)")
    if abs(x) > 0.5 * pitch_width_m + r:
        raise ValueError(f"ball position ({x:g}, {y:g}) m is off the pitch (|x| <= "
                         f"{0.5 * pitch_width_m:g} m)")
    if math.hypot(x, y) < 1e-6:
        raise ValueError("ball position: the centre of the goal line (0, 0) has no direction "
                         "to the goal; move the ball")
    half, height = 0.5 * preset.goal.width_m, preset.goal.height_m
    side, depth = half + 0.5 * float(frame.width_m), float(frame.net_depth_m)
    if y >= r and not (abs(x) <= side - r and z <= height + float(frame.width_m) - r
                       and y <= depth - r):
        raise ValueError(f"ball position ({x}, {y}, {z}) m is wholly behind the goal line "
                         "outside the goal (out of play) or in its net; inside the goal it "
                         f"needs |x| <= {side - r:.3f} m, y <= {depth - r:.3f} m")
    # Only a ball near the frame can overlap it: a cheap box test first, so that the usual
    # spots run no array program here.
    reach = float(frame.width_m) + r
    near_post = abs(abs(x) - half) < reach + 0.1 and y > -reach - 0.1 and y < reach
    near_bar = abs(x) < half + reach and z > height - reach and y > -reach - 0.1 and y < reach
    if near_post or near_bar:
        gap = float(np.min(np.asarray(piece_distances(as_array([x, y, z], float), frame)))) - r
        if gap < -1e-9:
            raise ValueError(f"ball position ({x}, {y}, {z}) m overlaps the goal frame by "
                             f"{-gap:.3f} m: a ball can at most touch a post or the bar")
    return [x, y, z]


def spot(preset: Preset | str, position_m, name: str = "spot", wall: Wall | None = None, *,
         frame: Frame | None = None, surface: Surface | str | None = None,
         pitch_width_m: float | None = None):
    """A kick from any spot.

    Arguments:
        preset: the sport or its name.
        position_m: ball centre (x, y[, z]) in the pitch frame, m; z defaults to the radius
            (the ball on the ground). The ball may be on the pitch, on the goal line or in
            the goal, touching but not overlapping the frame.
        name: scenario name.
        wall: optional wall.
        frame: the goal frame (default: the preset's goal with round 12 cm woodwork, or
            8 cm for futsal: :func:`kickopt._frame.frame_for`).
        surface: the ground, a :class:`kickopt._surfaces.Surface` or a preset name
            (default grass for football, the court for futsal).
        pitch_width_m: distance between the touch lines (default: the preset's).

    Returns:
        The scenario.
    """
    from ._surfaces import get_surface

    preset = get_preset(preset) if isinstance(preset, str) else preset
    frame = frame_for(preset.name, preset.goal) if frame is None else frame
    if surface is None:
        surface = default_surface(preset.name)
    elif isinstance(surface, str):
        surface = get_surface(surface)
    width = preset.pitch_width_m if pitch_width_m is None else float(pitch_width_m)
    if not (math.isfinite(width) and preset.goal.width_m + 2.0 < width
            <= preset.max_pitch_width_m):
        raise ValueError(f"pitch width {width:g} m outside {preset.goal.width_m + 2.0:g} to "
                         f"{preset.max_pitch_width_m:g} m (Law 1's widest {preset.name} pitch)")
    return Scenario(
        name=name,
        preset=preset.name,
        ball_position_m=as_array(_position(preset, position_m, frame, width), float),
        ball_radius_m=preset.ball.radius_m,
        frame=frame,
        surface=surface,
        pitch_width_m=width,
        wall=wall,
    )


def corner(
    preset: Preset | str = FOOTBALL,
    side: str = "left",
    pitch_width_m: float | None = None,
    offset_m: float = 0.5,
    **kwargs,
) -> Scenario:
    """A corner kick: the ball inside the 1 m arc at the corner flag (±pitch_width/2, 0).

    Arguments:
        preset: the sport.
        side: ``"left"`` (x < 0) or ``"right"`` corner, seen from the pitch facing the goal.
        pitch_width_m: pitch width (default: the preset's, 68 m for football).
        offset_m: distance of the ball centre from the flag along the arc's bisector, m.
        **kwargs: ``frame``, ``surface`` as for :func:`spot`.

    Returns:
        The scenario.
    """
    preset = get_preset(preset) if isinstance(preset, str) else preset
    if side not in ("left", "right"):
        raise ValueError(f"corner side {side!r}: valid sides are left, right")
    width = preset.pitch_width_m if pitch_width_m is None else float(pitch_width_m)
    # Law 1 sets the width within limits (football 45-90 m, futsal 16-25 m); narrower
    # practice pitches are allowed down to the goal and a metre either side.
    if not (math.isfinite(width) and preset.goal.width_m + 2.0 < width
            <= preset.max_pitch_width_m):
        raise ValueError(f"pitch width {width:g} m outside {preset.goal.width_m + 2.0:g} to "
                         f"{preset.max_pitch_width_m:g} m (Law 1's widest {preset.name} pitch)")
    if not 0.0 < offset_m < 1.0:
        raise ValueError(f"corner offset {offset_m} m outside the 1 m arc (0 to 1 m)")
    sign = -1.0 if side == "left" else 1.0
    d = offset_m / math.sqrt(2.0)
    return spot(preset, (sign * (width / 2.0 - d), -d), name=f"corner-{side}",
                pitch_width_m=width, **kwargs)


def free_kick(
    preset: Preset | str = FOOTBALL,
    position_m=(0.0, -20.0),
    wall_players: int = 4,
    wall_height_m: float = WALL_HEIGHT_M,
    wall_offset_m: float = 0.0,
    **kwargs,
) -> Scenario:
    """A direct free kick with a wall 9.15 m away, covering the near-post side.

    The wall stands square to the line ball -> goal centre, 9.15 m from the ball, with its
    outer end on the line from the ball to the near post (the keeper covers the rest of the
    goal), as defending teams set it; for a ball within 0.5 m of the centre line the near
    post is the right one (+x), so the far top corner (``top-corner``) is the left one.

    Arguments:
        preset: the sport.
        position_m: ball centre (x, y[, z]), m.
        wall_players: players in the wall (0 for none).
        wall_height_m: wall height, m.
        wall_offset_m: shift of the wall along itself from that placement, m, positive
            towards +x (seen from the ball).
        **kwargs: ``frame``, ``surface``, ``pitch_width_m`` as for :func:`spot`.

    Returns:
        The scenario.
    """
    preset = get_preset(preset) if isinstance(preset, str) else preset
    pos = [float(v) for v in position_m]
    if len(pos) < 3:
        pos.append(preset.ball.radius_m)
    if not all(math.isfinite(v) for v in pos):
        raise ValueError(f"ball position {position_m} is not finite")
    if pos[1] >= 0.0:
        raise ValueError(f"free kick from y = {pos[1]} m: a free kick is taken on the pitch "
                         "(y < 0)")
    if not 0 <= int(wall_players) <= 10 or int(wall_players) != wall_players:
        raise ValueError(f"wall players {wall_players}: valid range is 0 to 10")
    if not (math.isfinite(wall_height_m) and 0.5 <= wall_height_m <= 3.0):
        raise ValueError(f"wall height {wall_height_m} m outside 0.5 to 3.0 m")
    if not (math.isfinite(wall_offset_m) and abs(wall_offset_m) <= 10.0):
        raise ValueError(f"wall offset {wall_offset_m} m outside -10 to 10 m")
    distance = math.hypot(pos[0], pos[1])
    if wall_players and distance <= WALL_DISTANCE_M + 0.5:
        raise ValueError(
            f"free kick {distance:.2f} m from the goal centre leaves no room for a wall at "
            f"{WALL_DISTANCE_M} m: use --wall-players 0 or a spot further than "
            f"{WALL_DISTANCE_M + 0.5} m"
        )
    wall = None
    if wall_players:
        normal = [-pos[0] / distance, -pos[1] / distance]
        tangent = [-normal[1], normal[0]]  # seen from the ball: to its right for a kick at +y
        half = 0.5 * WALL_PLAYER_WIDTH_M * wall_players
        side = 1.0 if pos[0] >= -0.5 else -1.0
        post = [side * 0.5 * (preset.goal.width_m + preset.goal.line_width_m),
                -0.5 * preset.goal.line_width_m]
        to_post = [post[0] - pos[0], post[1] - pos[1]]
        reach = WALL_DISTANCE_M / (normal[0] * to_post[0] + normal[1] * to_post[1])
        outer = reach * (tangent[0] * to_post[0] + tangent[1] * to_post[1])
        # From its outer end on the near-post line, the wall reaches towards the centre line.
        along = outer - math.copysign(half, outer) + wall_offset_m * math.copysign(
            1.0, tangent[0] if tangent[0] else 1.0)
        centre = [pos[0] + WALL_DISTANCE_M * normal[0] + along * tangent[0],
                  pos[1] + WALL_DISTANCE_M * normal[1] + along * tangent[1]]
        wall = Wall(
            centre_m=as_array(centre, float),
            normal=as_array(normal, float),
            half_width_m=half,
            height_m=float(wall_height_m),
        )
    return spot(preset, pos, name="free-kick", wall=wall, **kwargs)


def penalty(preset: Preset | str = FOOTBALL, **kwargs) -> Scenario:
    """A penalty from the preset's (first) penalty mark (``kwargs`` as for :func:`spot`)."""
    preset = get_preset(preset) if isinstance(preset, str) else preset
    return spot(preset, (0.0, -preset.penalty_marks_m[0]), name="penalty", **kwargs)


def futsal_penalty(**kwargs) -> Scenario:
    """A futsal penalty from the 6 m mark (``kwargs`` as for :func:`spot`)."""
    return spot(FUTSAL, (0.0, -6.0), name="futsal-penalty", **kwargs)


def futsal_second_penalty(**kwargs) -> Scenario:
    """A futsal kick from the second penalty mark, 10 m (``kwargs`` as for :func:`spot`)."""
    return spot(FUTSAL, (0.0, -10.0), name="futsal-second-penalty", **kwargs)
