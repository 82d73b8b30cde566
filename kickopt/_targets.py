"""Named targets in the goal plane: where the ball centre should cross y = 0."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._scenario import Scenario

TARGETS = ("top-corner", "near-top-corner", "top-left", "top-right", "bottom-left",
           "bottom-right", "centre", "band")
# Seed 001's penalty band: ball centre 1.70-1.85 m high, 1.40 m from the centre line.
BAND_LOW_M, BAND_HIGH_M, BAND_OFFSET_M = 1.70, 1.85, 1.40


class Target(NamedTuple):
    """A goal-plane target.

    Attributes:
        name: as given on the command line.
        x_m, z_m: ball-centre crossing point, m.
        notes: remarks for the output (e.g. the target is not a clean goal).
    """

    name: str
    x_m: float
    z_m: float
    notes: tuple[str, ...] = ()


def resolve_target(spec: str, scenario: Scenario, clearance_m: float = 0.05,
                   side: str = "left") -> Target:
    """The target a name (or ``X,Z`` in metres) means for a scenario.

    Arguments:
        spec: one of :data:`TARGETS` or ``"X,Z"``.
        scenario: the kick's scenario (ball position, goal, ball radius).
        clearance_m: named corners lie one ball radius plus this inside the frame.
        side: ``band`` side, ``left`` (x < 0) or ``right``.

    Returns:
        The :class:`Target`.
    """
    r = float(scenario.ball_radius_m)
    half, height = 0.5 * float(scenario.goal_width_m), float(scenario.goal_height_m)
    x_in, z_top, z_low = half - r - clearance_m, height - r - clearance_m, r + clearance_m
    ball_x = float(np.asarray(scenario.ball_position_m)[0])
    # The far corner; for a ball within 0.5 m of the centre line, the kicker's left (x < 0).
    far = 1.0 if ball_x < -0.5 else -1.0
    named = {
        "top-corner": (far * x_in, z_top),
        "near-top-corner": (-far * x_in, z_top),
        "top-left": (-x_in, z_top),
        "top-right": (x_in, z_top),
        "bottom-left": (-x_in, z_low),
        "bottom-right": (x_in, z_low),
        "centre": (0.0, 0.5 * height),
        "band": ((-1.0 if side == "left" else 1.0) * BAND_OFFSET_M,
                 0.5 * (BAND_LOW_M + BAND_HIGH_M)),
    }
    if spec in named:
        x, z = named[spec]
    else:
        try:
            x, z = (float(v) for v in spec.split(","))
        except ValueError:
            raise ValueError(f"--target {spec!r}: use one of {', '.join(TARGETS)} or X,Z in "
                             "metres") from None
    notes = []
    gap_x, gap_z = half - r - abs(x), height - r - z
    if min(gap_x, gap_z) <= 0.0:
        notes.append(f"the target ({x:+.3f}, {z:.3f}) m is not a clean goal: a ball centred "
                     f"there is {min(gap_x, gap_z):+.3f} m inside the clean-entry opening "
                     f"(|x| <= {half - r:.2f} m, z <= {height - r:.2f} m) and touches or "
                     "misses the frame")
    return Target(spec, float(x), float(z), tuple(notes))
