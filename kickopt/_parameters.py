"""Named parameters of a kick and of the ``aero`` model, in the units of the command line.

Sweeps (a grid axis, a Monte Carlo noise term), sensitivities (a Jacobian column) and model
fits (a fitted quantity) all address parameters by these names. Values are in user units
(m/s, degrees, rev/s, kg/m^3, plain factors); :func:`apply` converts them to SI and puts them
into a :class:`~kickopt.Kick` and a model. It is pure and traceable, so a vmapped caller
gives every lane its own kick and its own model.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._kick import TWO_PI, Kick
from ._models import AbstractModel, Aero, GoffCarreDrag


class Parameter(NamedTuple):
    """One named parameter.

    Attributes:
        name: command-line name (``speed``, ``cd_scale``, ``wind_x``, ...).
        key: JSON key, the name with its unit (``speed_mps``, ``elevation_deg``, ...).
        unit: user unit for output (``m/s``, ``deg``, ...; empty for a factor).
        si_per_unit: SI value of one user unit (radians per degree, ...).
        step: the change a sensitivity table is quoted per, user units (0.01 of a scale
            factor: one per cent of C_D; one degree; ...).
        lo, hi: valid range, user units.
        kind: ``"kick"`` or ``"model"``.
    """

    name: str
    key: str
    unit: str
    si_per_unit: float
    step: float
    lo: float
    hi: float
    kind: str


_DEG = math.pi / 180.0

PARAMETERS: dict[str, Parameter] = {
    p.name: p
    for p in (
        Parameter("speed", "speed_mps", "m/s", 1.0, 1.0, 0.0, 60.0, "kick"),
        Parameter("elevation", "elevation_deg", "deg", _DEG, 1.0, -90.0, 90.0, "kick"),
        Parameter("azimuth", "azimuth_deg", "deg", _DEG, 1.0, -180.0, 180.0, "kick"),
        Parameter("sidespin", "sidespin_rps", "rev/s", TWO_PI, 1.0, -50.0, 50.0, "kick"),
        Parameter("topspin", "topspin_rps", "rev/s", TWO_PI, 1.0, -50.0, 50.0, "kick"),
        Parameter("cd_scale", "cd_scale", "", 1.0, 0.01, 0.0, 5.0, "model"),
        Parameter("cl_scale", "cl_scale", "", 1.0, 0.01, 0.0, 5.0, "model"),
        Parameter("drag_crisis_speed", "drag_crisis_speed_mps", "m/s", 1.0, 1.0, 0.0, 40.0,
                  "model"),
        Parameter("air_density", "air_density_kgpm3", "kg/m^3", 1.0, 0.01, 0.5, 1.5, "model"),
        Parameter("wind_x", "wind_x_mps", "m/s", 1.0, 1.0, -30.0, 30.0, "model"),
        Parameter("wind_y", "wind_y_mps", "m/s", 1.0, 1.0, -30.0, 30.0, "model"),
        Parameter("spin_decay", "spin_decay_s", "s", 1.0, 1.0, 0.1, 1000.0, "model"),
    )
}
"""Every parameter by name, kick parameters first."""

KICK_PARAMETERS = tuple(n for n, p in PARAMETERS.items() if p.kind == "kick")
MODEL_PARAMETERS = tuple(n for n, p in PARAMETERS.items() if p.kind == "model")

_KICK_FIELDS = {"speed": "speed_mps", "elevation": "elevation_rad", "azimuth": "azimuth_rad",
                "sidespin": "sidespin_radps", "topspin": "topspin_radps"}


def check_names(names: Sequence[str], model: AbstractModel, what: str = "parameter") -> None:
    """Raise ``ValueError`` (one line) for unknown names or model parameters the model lacks.

    Arguments:
        names: parameter names.
        model: the model they will be applied to.
        what: how the message calls them (``grid axis``, ...).
    """
    for name in names:
        if name not in PARAMETERS:
            raise ValueError(f"unknown {what} {name!r}: valid names are "
                             f"{', '.join(PARAMETERS)}")
        if PARAMETERS[name].kind == "model" and not isinstance(model, Aero):
            raise ValueError(f"{what} {name} is a parameter of the aero model, not of "
                             f"{model.name}: use --model aero")
        if name == "drag_crisis_speed" and not isinstance(model.drag, GoffCarreDrag):
            raise ValueError(f"{what} {name} needs the Goff & Carré drag law")
    if len(set(names)) != len(names):
        raise ValueError(f"each {what} may be given once: {', '.join(names)}")


def _model_getter(name: str):
    return {
        "cd_scale": lambda m: m.cd_scale,
        "cl_scale": lambda m: m.cl_scale,
        "drag_crisis_speed": lambda m: m.drag.crisis_speed_mps,
        "air_density": lambda m: m.air_density_kgpm3,
        "wind_x": lambda m: m.wind_mps[0],
        "wind_y": lambda m: m.wind_mps[1],
        "spin_decay": lambda m: m.spin_decay_s,
    }[name]


def values(kick: Kick, model: AbstractModel, names: Sequence[str]) -> list[float]:
    """The current values of the named parameters, user units (host floats).

    Arguments:
        kick: the kick.
        model: the model (an :class:`~kickopt.Aero` for model parameters).
        names: parameter names.

    Returns:
        One float per name.
    """
    out = []
    for name in names:
        p = PARAMETERS[name]
        if p.kind == "kick":
            si = getattr(kick, _KICK_FIELDS[name])
        else:
            si = _model_getter(name)(model)
        out.append(float(si) / p.si_per_unit)
    return out


def apply(
    kick: Kick, model: AbstractModel, names: Sequence[str], user_values: Float[Array, " P"]
) -> tuple[Kick, AbstractModel]:
    """Replace the named parameters of a kick and a model. Traceable and differentiable.

    Arguments:
        kick: the base kick (SI).
        model: the base model.
        names: parameter names (static).
        user_values: their new values, user units, ``(len(names),)``, or
            ``(len(names), L)`` for ``L`` lanes at once (every field a parameter touches
            then has a leading axis of ``L``, the others keep their shapes).

    Returns:
        ``(kick, model)`` with the values in place (SI inside).
    """
    updates = {}
    for i, name in enumerate(names):
        p = PARAMETERS[name]
        si = user_values[i] * p.si_per_unit
        if p.kind == "kick":
            updates[_KICK_FIELDS[name]] = si
        elif name in ("wind_x", "wind_y"):
            # One wind per lane where the values are an array of lanes (a sweep's block).
            wind = jnp.asarray(model.wind_mps, si.dtype)
            wind = jnp.broadcast_to(wind, jnp.shape(si) + (3,)) if jnp.ndim(si) else wind
            wind = wind.at[..., "xy".index(name[-1])].set(si)
            model = eqx.tree_at(lambda m: m.wind_mps, model, wind)
        else:
            model = eqx.tree_at(_model_getter(name), model, si)
    return kick._replace(**updates), model
