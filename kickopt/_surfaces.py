"""Playing surfaces: how the ball bounces, skids and rolls on the ground.

A surface has a normal restitution ``e`` (rebound speed over impact speed), a sliding
friction coefficient ``mu`` (bounces and skids), a tangential restitution at grip ``e_x``
(Cross, Am. J. Phys. 70 (2002) 482) and a rolling deceleration (the surface's rolling
resistance; the flight model adds air drag on top). :func:`kickopt._contacts.bounce` uses
them at every impact; a ball on the ground skids with ``mu`` until its contact point comes
to rest, then rolls with the rolling deceleration until it stops.
"""

from __future__ import annotations

import math

import equinox as eqx
from jaxtyping import Array, Float

from ._arrays import as_array

# Vertical ball rebound of the FIFA Quality Programme for Football Turf (Handbook of
# Requirements, 2015; FIFA Quality Pro): a ball dropped from 2.00 m (its bottom) rebounds
# 0.60-0.85 m; the turf preset takes the centre, 0.725 m: e = sqrt(0.725 / 2.00).
TURF_RESTITUTION = math.sqrt(0.725 / 2.00)
# FIFA's rolling test: a ball leaves a ramp at 3.4 m/s and must stop after 4-8 m. The turf
# preset's rolling deceleration puts the centre of that range, 6.0 m, on the aero model:
# with air drag k C_D v^2 (k = rho A / 2m = 0.0531 /m, C_D = 0.50 below the drag crisis,
# Goff & Carre 2010) and a constant deceleration a, a roll from v0 stops after
# d = ln(1 + k C_D v0^2 / a) / (2 k C_D), so d = 6.0 m gives a = 0.818 m/s^2.
TURF_ROLLING_DECELERATION_MPS2 = 0.818
# Natural turf: Baker, "Standards for the playing quality of artificial turf for association
# football", ASTM STP 1073 (1990) 48-57, measured six professional natural-turf pitches over
# a wide range of weather: ball rebound resilience (3 m drop) interquartile 31.7-44.4 %;
# the grass preset takes the middle, 38 %, e = sqrt(0.38). Almost 90 % of the natural-turf
# ball decelerations lay in 0.45-1.5 m/s^2; the preset takes their geometric centre,
# 0.82 m/s^2, as the surface's own rolling deceleration.
GRASS_RESTITUTION = math.sqrt(0.38)
GRASS_ROLLING_DECELERATION_MPS2 = math.sqrt(0.45 * 1.5)
# FIFA Futsal Laws of the Game (2023/24), Law 2: a futsal ball dropped from 2 m rebounds
# 50-65 cm at its first bounce; the court preset takes the centre, 57.5 cm.
FUTSAL_COURT_RESTITUTION = math.sqrt(0.575 / 2.0)
# No published ball-roll figure for futsal courts is known to us (EN 14904 sets none for
# indoor sports floors); 0.15 m/s^2 is an order-of-magnitude choice for an inflated ball on
# a hard floor, a fifth of grass's.
FUTSAL_COURT_ROLLING_DECELERATION_MPS2 = 0.15
# Sliding friction: no published measurement of a ball sliding on grass, turf or a court is
# known to us. 0.6 is the top of the range measured for match-ball covers (0.37-0.62,
# Hasan et al., Proceedings 49 (2020) 92) and makes every bounce steeper than about 30 deg
# grip (Cross 2002: a ball without spin slides throughout only at low angles of incidence).
GROUND_FRICTION = 0.6
# Tangential restitution at grip (Cross 2002's e_x): 0 is a contact point that leaves the
# ground at rest (the rolling limit).
GROUND_GRIP_RESTITUTION = 0.0


class Surface(eqx.Module):
    """A ground surface.

    Attributes:
        name: preset name (for output).
        restitution: normal coefficient of restitution of the ball on it.
        friction: sliding friction coefficient (bounces, skids).
        grip_restitution: tangential restitution of the contact point at grip, ``e_x``.
        rolling_deceleration_mps2: rolling resistance as a deceleration, m/s^2.
    """

    name: str = eqx.field(static=True)
    restitution: Float[Array, ""] = eqx.field(converter=as_array)
    friction: Float[Array, ""] = eqx.field(converter=as_array)
    grip_restitution: Float[Array, ""] = eqx.field(converter=as_array)
    rolling_deceleration_mps2: Float[Array, ""] = eqx.field(converter=as_array)


_PRESETS = {
    "grass": (GRASS_RESTITUTION, GROUND_FRICTION, GROUND_GRIP_RESTITUTION,
              GRASS_ROLLING_DECELERATION_MPS2),
    "turf": (TURF_RESTITUTION, GROUND_FRICTION, GROUND_GRIP_RESTITUTION,
             TURF_ROLLING_DECELERATION_MPS2),
    "futsal-court": (FUTSAL_COURT_RESTITUTION, GROUND_FRICTION, GROUND_GRIP_RESTITUTION,
                     FUTSAL_COURT_ROLLING_DECELERATION_MPS2),
}
SURFACES = tuple(_PRESETS)


def get_surface(name: str, **overrides) -> Surface:
    """A surface preset: ``grass``, ``turf`` or ``futsal-court``.

    Arguments:
        name: the preset.
        **overrides: field values to replace (e.g. ``restitution=0.5``).

    Returns:
        The :class:`Surface`.
    """
    try:
        e, mu, e_x, roll = _PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown surface {name!r}: valid surfaces are "
                         f"{', '.join(SURFACES)}") from None
    values = dict(restitution=e, friction=mu, grip_restitution=e_x,
                  rolling_deceleration_mps2=roll)
    values.update(overrides)
    return Surface(name=name, **values)


def default_surface(preset_name: str) -> Surface:
    """Grass for football, the court for futsal."""
    return get_surface("futsal-court" if preset_name == "futsal" else "grass")
