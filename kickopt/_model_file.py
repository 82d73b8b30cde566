"""Model files: a ball-flight model (e.g. one fitted by ``kickopt fit``) as JSON.

``simulate``, ``solve``, ``sweep`` and ``sensitivity`` take one with ``--model-file``. The
format::

    {"format": "kickopt-model", "version": 1, "model": "aero",
     "radius_m": 0.11, "mass_kg": 0.43, "air_density_kgpm3": 1.2, "gravity_mps2": 9.81,
     "wind_mps": [0, 0, 0], "spin_decay_s": 8.0, "cd_scale": 1.0, "cl_scale": 1.0,
     "drag": {"law": "goff-carre", "crisis_speed_mps": 12.19},
     "lift": {"law": "saturating", "c_max": 0.375, "s_half": 0.102},
     "fit": {...}}

``vacuum`` files carry ``gravity_mps2``; ``seed-corner`` files the paper's four constants.
``fit`` (optional, free-form) records where the values came from; unknown keys are ignored.
"""

from __future__ import annotations

import json
import math
from typing import Any

from ._files import atomic_write_json
from ._models import (
    AbstractModel,
    Aero,
    ConstantDrag,
    ConstantLift,
    GoffCarreDrag,
    SaturatingLift,
    SeedCorner,
    Vacuum,
)

FORMAT = "kickopt-model"
VERSION = 1


def _f(x) -> float:
    return float(x)


def model_to_dict(model: AbstractModel) -> dict[str, Any]:
    """The JSON-ready description of a model (without ``fit``).

    Arguments:
        model: an :class:`~kickopt.Aero`, :class:`~kickopt.Vacuum` or
            :class:`~kickopt.SeedCorner`.

    Returns:
        The dict of the model file format.
    """
    head = {"format": FORMAT, "version": VERSION, "model": model.name}
    if isinstance(model, Vacuum):
        return {**head, "gravity_mps2": _f(model.gravity_mps2)}
    if isinstance(model, SeedCorner):
        return {**head, "drag_coefficient": _f(model.drag_coefficient),
                "lift_coefficient": _f(model.lift_coefficient),
                "gamma_deg": math.degrees(_f(model.gamma_rad)),
                "gravity_mps2": _f(model.gravity_mps2)}
    if not isinstance(model, Aero):
        raise ValueError(f"model {model.name!r} cannot be written to a model file")
    if isinstance(model.drag, GoffCarreDrag):
        drag = {"law": "goff-carre", "crisis_speed_mps": _f(model.drag.crisis_speed_mps)}
    elif isinstance(model.drag, ConstantDrag):
        drag = {"law": "constant", "drag_coefficient": _f(model.drag.drag_coefficient)}
    else:
        raise ValueError(f"drag law {type(model.drag).__name__} cannot be written to a file")
    if isinstance(model.lift, SaturatingLift):
        lift = {"law": "saturating", "c_max": _f(model.lift.c_max),
                "s_half": _f(model.lift.s_half)}
    elif isinstance(model.lift, ConstantLift):
        lift = {"law": "constant", "lift_coefficient": _f(model.lift.lift_coefficient)}
    else:
        raise ValueError(f"lift law {type(model.lift).__name__} cannot be written to a file")
    return {**head, "radius_m": _f(model.radius_m), "mass_kg": _f(model.mass_kg),
            "air_density_kgpm3": _f(model.air_density_kgpm3),
            "gravity_mps2": _f(model.gravity_mps2),
            "wind_mps": [_f(v) for v in model.wind_mps],
            "spin_decay_s": _f(model.spin_decay_s), "cd_scale": _f(model.cd_scale),
            "cl_scale": _f(model.cl_scale), "drag": drag, "lift": lift}


# Valid ranges of the numbers a file may carry (the command line's, where it has them).
_RANGES = {
    "radius_m": (0.05, 0.2), "mass_kg": (0.1, 1.0), "air_density_kgpm3": (0.5, 1.5),
    "gravity_mps2": (9.7, 9.9), "spin_decay_s": (0.1, 1000.0), "cd_scale": (0.0, 5.0),
    "cl_scale": (0.0, 5.0), "crisis_speed_mps": (0.0, 40.0), "drag_coefficient": (0.0, 2.0),
    "lift_coefficient": (0.0, 2.0), "c_max": (0.0, 2.0), "s_half": (1e-3, 2.0),
    "gamma_deg": (-180.0, 180.0),
}


def _number(d: dict, key: str, where: str) -> float:
    if key not in d:
        raise ValueError(f"{where}: missing {key!r}")
    try:
        value = float(d[key])
    except (TypeError, ValueError):
        raise ValueError(f"{where}: {key} must be a number, got {d[key]!r}") from None
    lo, hi = _RANGES.get(key, (-math.inf, math.inf))
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ValueError(f"{where}: {key} {value:g} is outside the valid range [{lo:g}, {hi:g}]")
    return value


def model_from_dict(d: dict[str, Any], where: str = "model file") -> AbstractModel:
    """The model a model-file dict describes (``ValueError`` with one line if invalid).

    Arguments:
        d: the parsed JSON.
        where: how messages name the source.

    Returns:
        The model.
    """
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ValueError(f"{where}: not a kickopt model file (no \"format\": \"{FORMAT}\")")
    if d.get("version") != VERSION:
        raise ValueError(f"{where}: version {d.get('version')!r} is not supported "
                         f"(this kickopt reads version {VERSION})")
    name = d.get("model")
    if name == "vacuum":
        return Vacuum(gravity_mps2=_number(d, "gravity_mps2", where))
    if name == "seed-corner":
        return SeedCorner(drag_coefficient=_number(d, "drag_coefficient", where),
                          lift_coefficient=_number(d, "lift_coefficient", where),
                          gamma_rad=math.radians(_number(d, "gamma_deg", where)),
                          gravity_mps2=_number(d, "gravity_mps2", where))
    if name != "aero":
        raise ValueError(f"{where}: model {name!r}: valid models are aero, vacuum, seed-corner")
    drag, lift = d.get("drag", {}), d.get("lift", {})
    if not isinstance(drag, dict) or not isinstance(lift, dict):
        raise ValueError(f"{where}: drag and lift must be objects")
    if drag.get("law") == "goff-carre":
        drag_law = GoffCarreDrag(crisis_speed_mps=_number(drag, "crisis_speed_mps", where))
    elif drag.get("law") == "constant":
        drag_law = ConstantDrag(_number(drag, "drag_coefficient", where))
    else:
        raise ValueError(f"{where}: drag law {drag.get('law')!r}: valid laws are goff-carre, "
                         "constant")
    if lift.get("law") == "saturating":
        lift_law = SaturatingLift(_number(lift, "c_max", where), _number(lift, "s_half", where))
    elif lift.get("law") == "constant":
        lift_law = ConstantLift(_number(lift, "lift_coefficient", where))
    else:
        raise ValueError(f"{where}: lift law {lift.get('law')!r}: valid laws are saturating, "
                         "constant")
    wind = d.get("wind_mps", [0.0, 0.0, 0.0])
    if (not isinstance(wind, list) or len(wind) != 3
            or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in wind)
            or math.hypot(*wind) > 30.0):
        raise ValueError(f"{where}: wind_mps must be three finite numbers of at most 30 m/s")
    return Aero(radius_m=_number(d, "radius_m", where), mass_kg=_number(d, "mass_kg", where),
                air_density_kgpm3=_number(d, "air_density_kgpm3", where),
                gravity_mps2=_number(d, "gravity_mps2", where),
                wind_mps=[float(v) for v in wind],
                spin_decay_s=_number(d, "spin_decay_s", where),
                cd_scale=_number(d, "cd_scale", where), cl_scale=_number(d, "cl_scale", where),
                drag=drag_law, lift=lift_law)


def save_model_file(path: str, model: AbstractModel, fit: dict | None = None) -> None:
    """Write a model file atomically.

    Arguments:
        path: destination (``.json``).
        model: the model.
        fit: optional record of how it was obtained.
    """
    d = model_to_dict(model)
    if fit is not None:
        d["fit"] = fit
    atomic_write_json(path, d)


def load_model_file(path: str) -> AbstractModel:
    """Read a model file (``ValueError`` with one line when unreadable or invalid).

    Arguments:
        path: the file.

    Returns:
        The model.
    """
    try:
        with open(path) as f:
            d = json.load(f)
    except OSError as exc:
        raise ValueError(f"--model-file {path!r}: {exc.strerror or exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"--model-file {path!r}: not JSON ({exc})") from None
    return model_from_dict(d, where=f"--model-file {path!r}")
