"""Kick parameters and the launch state they give (DESIGN.md, "Kick parameters")."""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._arrays import as_array

TWO_PI = 2.0 * math.pi


class Kick(NamedTuple):
    """A kick at launch, in SI units. Each field may be a scalar or a batch (for ``vmap``).

    Attributes:
        speed_mps: launch speed, m/s.
        elevation_rad: angle above the horizontal, rad.
        azimuth_rad: horizontal angle from the line ball -> goal centre, positive towards +x
            (clockwise seen from above), rad.
        sidespin_radps: spin about the vertical, positive counter-clockwise seen from above
            (curls the ball to the kicker's left), rad/s.
        topspin_radps: spin about z × v_h, positive dips the ball, rad/s.
        riflespin_radps: spin about the launch velocity (no Magnus force), rad/s.
    """

    speed_mps: Float[Array, ""] | float
    elevation_rad: Float[Array, ""] | float
    azimuth_rad: Float[Array, ""] | float
    sidespin_radps: Float[Array, ""] | float = 0.0
    topspin_radps: Float[Array, ""] | float = 0.0
    riflespin_radps: Float[Array, ""] | float = 0.0

    @classmethod
    def from_cli_units(
        cls,
        speed_mps: float,
        elevation_deg: float,
        azimuth_deg: float,
        sidespin_rps: float = 0.0,
        topspin_rps: float = 0.0,
        riflespin_rps: float = 0.0,
    ) -> Kick:
        """Build a kick from CLI units: degrees and revolutions per second."""
        # Host-side numpy: an eager jnp operation would compile a program of its own.
        def si(value, scale):
            return as_array(np.asarray(value, dtype=float) * scale)

        radian = math.pi / 180.0
        return cls(si(speed_mps, 1.0), si(elevation_deg, radian), si(azimuth_deg, radian),
                   si(sidespin_rps, TWO_PI), si(topspin_rps, TWO_PI),
                   si(riflespin_rps, TWO_PI))

    def to_cli_units(self) -> dict[str, float]:
        """The kick in CLI units (m/s, degrees, rev/s) as plain floats."""
        return {
            "speed_mps": float(self.speed_mps),
            "elevation_deg": math.degrees(float(self.elevation_rad)),
            "azimuth_deg": math.degrees(float(self.azimuth_rad)),
            "sidespin_rps": float(self.sidespin_radps) / TWO_PI,
            "topspin_rps": float(self.topspin_radps) / TWO_PI,
            "riflespin_rps": float(self.riflespin_radps) / TWO_PI,
        }


def launch_direction(
    ball_position: Float[Array, 3], azimuth_rad: Float[Array, ""]
) -> Float[Array, 2]:
    """Unit horizontal launch direction: the line ball -> goal centre turned by the azimuth.

    Arguments:
        ball_position: ball centre in the pitch frame, m.
        azimuth_rad: clockwise (seen from above) turn from the line to the goal centre.

    Returns:
        Unit vector (x, y).
    """
    to_goal = -ball_position[:2]
    to_goal = to_goal / jnp.linalg.norm(to_goal)
    c, s = jnp.cos(azimuth_rad), jnp.sin(azimuth_rad)
    # Clockwise rotation by the azimuth: (0, 1) turns to (sin a, cos a).
    return jnp.stack([to_goal[0] * c + to_goal[1] * s, -to_goal[0] * s + to_goal[1] * c])


def launch_state(kick: Kick, ball_position: Float[Array, 3]) -> Float[Array, 9]:
    """The state (position, velocity, spin vector) at launch.

    Arguments:
        kick: the kick.
        ball_position: ball centre at launch in the pitch frame, m.

    Returns:
        State vector ``[x, y, z, vx, vy, vz, wx, wy, wz]`` in m, m/s, rad/s.
    """
    h = launch_direction(ball_position, kick.azimuth_rad)
    ce, se = jnp.cos(kick.elevation_rad), jnp.sin(kick.elevation_rad)
    direction = jnp.stack([ce * h[0], ce * h[1], se])
    velocity = kick.speed_mps * direction
    z_hat = jnp.array([0.0, 0.0, 1.0])
    # Topspin axis z × v_h: for a kick along +y it is -x, so omega × v points down.
    topspin_axis = jnp.stack([-h[1], h[0], jnp.zeros_like(h[0])])
    spin = (
        kick.sidespin_radps * z_hat
        + kick.topspin_radps * topspin_axis
        + kick.riflespin_radps * direction
    )
    return jnp.concatenate([jnp.asarray(ball_position, dtype=velocity.dtype), velocity, spin])
