"""Set-piece scenarios in the pitch frame: where the ball is, the goal, and the wall if any."""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._arrays import as_array
from ._presets import FOOTBALL, FUTSAL, Preset, get_preset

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
    """Where and what is kicked, at which goal.

    Attributes:
        name: scenario name (for output).
        preset: the sport (ball and goal).
        ball_position_m: ball centre at launch in the pitch frame, m.
        goal_width_m, goal_height_m, line_width_m: the goal frame, m.
        ball_radius_m: ball radius (ground contact, Law 10 checks), m.
        wall: the defensive wall, or None.
    """

    name: str = eqx.field(static=True)
    preset: str = eqx.field(static=True)
    ball_position_m: Float[Array, 3] = eqx.field(converter=as_array)
    goal_width_m: Float[Array, ""] = eqx.field(converter=as_array)
    goal_height_m: Float[Array, ""] = eqx.field(converter=as_array)
    line_width_m: Float[Array, ""] = eqx.field(converter=as_array)
    ball_radius_m: Float[Array, ""] = eqx.field(converter=as_array)
    wall: Wall | None = None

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


def _position(preset: Preset, position_m) -> list[float]:
    x, y, *rest = (float(v) for v in position_m)
    z = rest[0] if rest else preset.ball.radius_m
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ValueError(f"ball position {position_m} is not finite")
    if y >= 0.0:
        raise ValueError(f"ball position y = {y} m must be on the pitch (y < 0)")
    # Law 1's largest pitch: a ball beyond it is no kick the tool can judge.
    half, length = 0.5 * preset.max_pitch_width_m, preset.max_pitch_length_m
    if abs(x) > half or y < -length:
        raise ValueError(f"ball position ({x:g}, {y:g}) m is off the largest {preset.name} "
                         f"pitch Law 1 allows (|x| <= {half:g} m, y >= -{length:g} m)")
    if z > BALL_HEIGHT_MAX_M:
        raise ValueError(f"ball centre height z = {z:g} m is above {BALL_HEIGHT_MAX_M:g} m")
    if z < preset.ball.radius_m - 1e-12:
        raise ValueError(
            f"ball centre height z = {z} m is below the ball radius {preset.ball.radius_m} m"
        )
    return [x, y, z]


def spot(preset: Preset | str, position_m, name: str = "spot", wall: Wall | None = None):
    """A kick from any spot.

    Arguments:
        preset: the sport or its name.
        position_m: ball centre (x, y[, z]) in the pitch frame, m; z defaults to the radius.
        name: scenario name.
        wall: optional wall.

    Returns:
        The scenario.
    """
    preset = get_preset(preset) if isinstance(preset, str) else preset
    return Scenario(
        name=name,
        preset=preset.name,
        ball_position_m=as_array(_position(preset, position_m), float),
        goal_width_m=preset.goal.width_m,
        goal_height_m=preset.goal.height_m,
        line_width_m=preset.goal.line_width_m,
        ball_radius_m=preset.ball.radius_m,
        wall=wall,
    )


def corner(
    preset: Preset | str = FOOTBALL,
    side: str = "left",
    pitch_width_m: float | None = None,
    offset_m: float = 0.5,
) -> Scenario:
    """A corner kick: the ball inside the 1 m arc at the corner flag (±pitch_width/2, 0).

    Arguments:
        preset: the sport.
        side: ``"left"`` (x < 0) or ``"right"`` corner, seen from the pitch facing the goal.
        pitch_width_m: pitch width (default: the preset's, 68 m for football).
        offset_m: distance of the ball centre from the flag along the arc's bisector, m.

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
    return spot(preset, (sign * (width / 2.0 - d), -d), name=f"corner-{side}")


def free_kick(
    preset: Preset | str = FOOTBALL,
    position_m=(0.0, -20.0),
    wall_players: int = 4,
    wall_height_m: float = WALL_HEIGHT_M,
    wall_offset_m: float = 0.0,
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

    Returns:
        The scenario.
    """
    preset = get_preset(preset) if isinstance(preset, str) else preset
    pos = _position(preset, position_m)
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
    return spot(preset, pos, name="free-kick", wall=wall)


def penalty(preset: Preset | str = FOOTBALL) -> Scenario:
    """A penalty from the preset's (first) penalty mark."""
    preset = get_preset(preset) if isinstance(preset, str) else preset
    return spot(preset, (0.0, -preset.penalty_marks_m[0]), name="penalty")


def futsal_penalty() -> Scenario:
    """A futsal penalty from the 6 m mark."""
    return spot(FUTSAL, (0.0, -6.0), name="futsal-penalty")


def futsal_second_penalty() -> Scenario:
    """A futsal kick from the second penalty mark, 10 m."""
    return spot(FUTSAL, (0.0, -10.0), name="futsal-second-penalty")
