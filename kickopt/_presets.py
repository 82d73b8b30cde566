"""Ball, goal, pitch and air presets (DESIGN.md, "Frames and units")."""

from __future__ import annotations

import math
from typing import NamedTuple

# Standard gravity, m/s^2 (CGPM 1901, 9.80665; DESIGN.md rounds to 9.81).
GRAVITY_MPS2 = 9.81
# Default air density, kg/m^3: ISA sea level at about 20 °C (DESIGN.md).
AIR_DENSITY_KGPM3 = 1.20


class Ball(NamedTuple):
    """A ball.

    Attributes:
        radius_m: radius in metres.
        mass_kg: mass in kilograms.
    """

    radius_m: float
    mass_kg: float

    @property
    def area_m2(self) -> float:
        """Cross-sectional area pi r^2 in m^2."""
        return math.pi * self.radius_m**2


class Goal(NamedTuple):
    """A goal frame in the pitch frame (posts' inner faces at x = ±width/2).

    Attributes:
        width_m: distance between the posts' inner faces.
        height_m: height of the crossbar's underside.
        line_width_m: width of the goal line, posts and bar.
    """

    width_m: float
    height_m: float
    line_width_m: float


class Preset(NamedTuple):
    """A sport: its ball, goal, default pitch width and penalty marks (y < 0, metres)."""

    name: str
    ball: Ball
    goal: Goal
    pitch_width_m: float
    penalty_marks_m: tuple[float, ...]
    max_pitch_length_m: float = 120.0
    max_pitch_width_m: float = 90.0


# Laws of the Game (IFAB 2024/25), Law 1 and Law 2: circumference 68-70 cm -> r = 0.110 m,
# mass 410-450 g -> 0.430 kg; goal 7.32 x 2.44 m, lines at most 12 cm; penalty mark 11 m;
# the pitch at most 120 m long and 90 m wide.
FOOTBALL = Preset(
    name="football",
    ball=Ball(radius_m=0.110, mass_kg=0.430),
    goal=Goal(width_m=7.32, height_m=2.44, line_width_m=0.12),
    pitch_width_m=68.0,
    penalty_marks_m=(11.0,),
    max_pitch_length_m=120.0,
    max_pitch_width_m=90.0,
)
# FIFA Futsal Laws of the Game 2023/24, Laws 1 and 2: circumference 62-64 cm -> r = 0.100 m,
# mass 400-440 g -> 0.420 kg; goal 3 x 2 m, lines 8 cm; penalty mark 6 m, second mark 10 m;
# the pitch at most 42 m long and 25 m wide.
FUTSAL = Preset(
    name="futsal",
    ball=Ball(radius_m=0.100, mass_kg=0.420),
    goal=Goal(width_m=3.00, height_m=2.00, line_width_m=0.08),
    pitch_width_m=20.0,
    penalty_marks_m=(6.0, 10.0),
    max_pitch_length_m=42.0,
    max_pitch_width_m=25.0,
)
PRESETS: dict[str, Preset] = {p.name: p for p in (FOOTBALL, FUTSAL)}


def get_preset(name: str) -> Preset:
    """Look up a preset by name.

    Arguments:
        name: ``"football"`` or ``"futsal"``.

    Returns:
        The preset.
    """
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(
            f"unknown preset {name!r}: valid presets are {', '.join(PRESETS)}"
        ) from None


def isa_air_density(altitude_m: float = 0.0, temperature_c: float = 20.0) -> float:
    """Air density from the International Standard Atmosphere pressure at an altitude.

    The pressure follows the ISA troposphere (ISO 2533:1975: p0 = 101325 Pa, T0 = 288.15 K,
    lapse rate L = 0.0065 K/m, molar mass M = 0.0289644 kg/mol, R* = 8.3144598 J/(mol K));
    the density uses the given air temperature (dry air, R = 287.058 J/(kg K)).

    Arguments:
        altitude_m: altitude above mean sea level, -500 to 11000 m.
        temperature_c: air temperature, -50 to 60 °C.

    Returns:
        Air density in kg/m^3 (about 1.204 at sea level and 20 °C).
    """
    if not -500.0 <= altitude_m <= 11000.0:
        raise ValueError(f"altitude {altitude_m} m outside -500 to 11000 m")
    if not -50.0 <= temperature_c <= 60.0:
        raise ValueError(f"temperature {temperature_c} °C outside -50 to 60 °C")
    p0, t0, lapse, molar, r_star, g0 = 101325.0, 288.15, 0.0065, 0.0289644, 8.3144598, 9.80665
    pressure = p0 * (1.0 - lapse * altitude_m / t0) ** (g0 * molar / (r_star * lapse))
    return pressure / (287.058 * (temperature_c + 273.15))
