"""Sensitivities of a kick: the Jacobian of where and when it crosses the goal line, and how
far each parameter alone may move before the outcome changes.

The Jacobian is ``jax.jacfwd`` through :func:`kickopt.simulate_unjitted` with respect to
every kick and model parameter (user units: per m/s, per degree, per rev/s, per unit of a
scale factor). The outputs depend only on the flight up to the goal-line crossing (or, for a
ball that never reaches it, up to where the flight ends), so the differentiated flight stops
one step-rounded second after that: its steps are the forward solve's own, and its tangents
are not carried through the rest of ``t_max``. Tolerances are found on the outcome itself,
not on the linearisation: a bracketing scan outwards along each parameter, then bisection
on the first change of outcome, all lanes in one vmapped program, judged on whole flights
at :func:`search_integrator`'s 100 ms steps (solve's tolerance scans use the same).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _programs
from ._evaluate import EVALUATION_STEP_S
from ._flight import default_model, simulate_unjitted
from ._integrate import RK4, AbstractIntegrator
from ._kick import Kick
from ._models import AbstractModel, Aero
from ._outcome import Outcome
from ._parameters import KICK_PARAMETERS, MODEL_PARAMETERS, PARAMETERS, apply, check_names
from ._parameters import values as parameter_values
from ._scenario import Scenario

OUTPUTS = ("crossing_x_m", "crossing_z_m", "flight_time_s", "margin_m")
"""What the Jacobian differentiates: the goal-plane crossing point (m), the time to the goal
line (s) and the margin inside the clean-entry opening (m). For a ball that never reaches the
line, the crossing and the time are NaN and the margin is where the flight ended (y, m)."""

# Typical uncertainty of each parameter, user units: the execution noise of solve's defaults
# for the kick; for the model, about the spread of published fits (C_D and C_L of different
# balls in Goff & Carré 2010 and Asai et al. 2007 differ by 5-10 %), the day-to-day range
# of sea-level air density (±0.03 kg/m^3) and a light breeze.
DEFAULT_NOISE = {"speed": 1.0, "elevation": 1.0, "azimuth": 1.0, "sidespin": 1.0,
                 "topspin": 1.0, "cd_scale": 0.05, "cl_scale": 0.1, "drag_crisis_speed": 1.0,
                 "air_density": 0.03, "wind_x": 1.0, "wind_y": 1.0, "spin_decay": 2.0}
# How far each tolerance is searched, user units.
TOLERANCE_SPAN = {"speed": 10.0, "elevation": 10.0, "azimuth": 10.0, "sidespin": 10.0,
                  "topspin": 10.0, "cd_scale": 0.5, "cl_scale": 0.5, "drag_crisis_speed": 5.0,
                  "air_density": 0.3, "wind_x": 10.0, "wind_y": 10.0, "spin_decay": 20.0}
# The bracketing scan: points at span * (k / SCAN_POINTS)^2, dense near the kick itself.
SCAN_POINTS = 96
BISECTIONS = 30
# The differentiated flight ends this long after the crossing, rounded up to whole units of
# it (few distinct programs), s.
TRUNCATION_S = 0.5


def default_parameters(model: AbstractModel) -> tuple[str, ...]:
    """The kick parameters, and the model's scale factors and conditions for ``aero``."""
    return KICK_PARAMETERS + (MODEL_PARAMETERS if isinstance(model, Aero) else ())


def _outputs(flight):
    return jnp.stack([flight.crossing_position_m[0], flight.crossing_position_m[2],
                      flight.crossing_t_s, flight.margin_m])


def _jacobian_unjitted(user_values, kick, model, scenario, integrator, names):
    def f(v):
        k, m = apply(kick, model, names, v)
        out = _outputs(simulate_unjitted(k, scenario, m, integrator))
        return out, out

    return jax.jacfwd(f, has_aux=True)(user_values)


_jacobian = eqx.filter_jit(_jacobian_unjitted)


def _run(name, unjitted, jitted, *args):
    # In the CLI (kickopt._programs enabled) an exported program on disk: a warm call
    # neither traces nor compiles it.
    if _programs.enabled():
        return _programs.call(name, unjitted, *args)
    return jitted(*args)


def _flight(kick, scenario, model, integrator):
    # The whole flight (bounces, frame, net, wall: README, "Whole and contact-free flights"),
    # the one the Jacobian differentiates and the tolerances scan, so that its outcome is
    # theirs and simulate's.
    return _run("sensitivity-flight", simulate_unjitted, _simulate_jitted, kick, scenario,
                model, integrator)


_simulate_jitted = eqx.filter_jit(simulate_unjitted)


def truncated(integrator: AbstractIntegrator, needed_s: float) -> AbstractIntegrator:
    """The integrator stopped at ``needed_s`` plus up to :data:`TRUNCATION_S`, s.

    Arguments:
        integrator: an :class:`~kickopt.RK4` or diffrax integrator.
        needed_s: the time the outputs depend on (the crossing, or the end of the flight).

    Returns:
        The same integrator with a shorter ``t_max_s`` (never longer than its own).
    """
    t_max = min(integrator.t_max_s,
                TRUNCATION_S * math.ceil((needed_s + TRUNCATION_S) / TRUNCATION_S))
    return dataclasses.replace(integrator, t_max_s=t_max)


def jacobian(
    kick: Kick,
    scenario: Scenario,
    model: AbstractModel | None = None,
    integrator: AbstractIntegrator | None = None,
    names: Sequence[str] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The Jacobian of :data:`OUTPUTS` with respect to the named parameters.

    Arguments:
        kick: the kick (SI).
        scenario: the set piece.
        model: the model (default ``aero`` for the scenario's ball).
        integrator: ``RK4()`` (default) or a diffrax integrator with
            ``adjoint=diffrax.ForwardMode()``.
        names: parameters (default :func:`default_parameters`).

    Returns:
        ``(outputs, jac)``: the four outputs ``(4,)`` and ``jac[i, j]`` = d output i / d
        parameter j per user unit of the parameter, ``(4, P)`` (NaN rows for the crossing
        and its time where the ball never reaches the line).
    """
    model = default_model(scenario) if model is None else model
    integrator = RK4() if integrator is None else integrator
    names = tuple(default_parameters(model) if names is None else names)
    check_names(names, model)
    kick = Kick(*(jnp.asarray(v, dtype=float) for v in kick))
    flight = _flight(kick, scenario, model, integrator)
    needed = float(flight.crossing_t_s) if bool(flight.crossed) else float(flight.end_t_s)
    values = jax.device_put(np.asarray(parameter_values(kick, model, names), float))
    jac, out = _run("sensitivity-jacobian", _jacobian_unjitted, _jacobian, values, kick, model,
                    scenario, truncated(integrator, needed), names)
    jac = np.array(jac)
    if not bool(flight.crossed):
        # No crossing: its point and time are NaN, and so are their derivatives (the flight's
        # NaN-safe selection gives zeros, which would read as "no effect").
        jac[:3] = np.nan
    return np.asarray(out), jac


def search_integrator(integrator: AbstractIntegrator) -> RK4:
    """The RK4 the tolerance search judges its flights with.

    Whole flights at 10 ms steps cost 5-14 ms each on this machine's CPU (every contact
    looked for at every step) and the search runs some 3000 of them: 30 s, against 3 s at
    100 ms steps (kickopt._evaluate.EVALUATION_STEP_S). Measured against the search at 2.5
    and 5 ms steps (which agree to 1e-6), on the test kicks of tests/test_sensitivity.py:
    the tolerances found at 100 ms are within 1.9e-4 of their unit (degrees, m/s, rev/s),
    those at 10 ms within 2.5e-3 (the bar's boundary in elevation); whole-flight outcomes of
    2048 random free kicks at 100 ms differ from 5 ms steps' for 2 (benchmarks/README.md,
    "Sweeps, sensitivity and model fit").

    Arguments:
        integrator: the integrator the Jacobian uses.

    Returns:
        RK4 at 100 ms steps (or the given RK4's own, where longer) to the same ``t_max_s``.
    """
    step = max(EVALUATION_STEP_S, integrator.step_s if isinstance(integrator, RK4) else 0.0)
    return RK4(step_s=step, t_max_s=integrator.t_max_s)


def _tolerance_search_unjitted(user_values, spans, lo, hi, kick, model, scenario, integrator,
                               names):
    """Brackets, then bisects, the first change of outcome along each parameter, down and up.

    One ``lax.while_loop`` whose every iteration simulates one kick per lane (lane 2i moves
    parameter i down, lane 2i + 1 up): a lane first steps outwards along the scan points
    until its outcome changes (or the scan ends), then halves its bracket. One copy of the
    flight in the program, however many scan points and bisections.
    """
    p = len(names)

    def outcome(v):
        k, m = apply(kick, model, names, v)
        return simulate_unjitted(k, scenario, m, integrator).outcome

    base = outcome(user_values)
    axis = jnp.repeat(jnp.eye(p, dtype=user_values.dtype), 2, axis=0)
    sign = jnp.tile(jnp.asarray([-1.0, 1.0], user_values.dtype), p)
    reach = sign * jnp.repeat(spans, 2)
    fractions = (jnp.arange(1, SCAN_POINTS + 1, dtype=user_values.dtype) / SCAN_POINTS) ** 2

    def point(lane_axis, distance):
        return jnp.clip(user_values + lane_axis * distance, lo, hi)

    def body(carry):
        scanned, halved, inner, outer, outer_code, found = carry
        scanning = ~found & (scanned < SCAN_POINTS)
        at = jnp.where(scanning, reach * fractions[jnp.minimum(scanned, SCAN_POINTS - 1)],
                       0.5 * (inner + outer))
        code = jax.vmap(outcome)(jax.vmap(point)(axis, at))
        same = code == base
        bisecting = found & (halved < BISECTIONS)
        new_found = scanning & ~same
        inner = jnp.where(scanning & same, at, jnp.where(bisecting & same, at, inner))
        outer = jnp.where(new_found | (bisecting & ~same), at, outer)
        outer_code = jnp.where(new_found | (bisecting & ~same), code, outer_code)
        return (scanned + scanning, halved + bisecting, inner, outer, outer_code,
                found | new_found)

    def cond(carry):
        scanned, halved, _, _, _, found = carry
        return jnp.any((~found & (scanned < SCAN_POINTS)) | (found & (halved < BISECTIONS)))

    lanes = 2 * p
    zeros = jnp.zeros(lanes, user_values.dtype)
    init = (jnp.zeros(lanes, int), jnp.zeros(lanes, int), zeros, zeros,
            jnp.full(lanes, base), jnp.zeros(lanes, bool))
    _, _, inner, outer, outer_code, found = jax.lax.while_loop(cond, body, init)
    return base, found, inner, outer, outer_code


_tolerance_search = eqx.filter_jit(_tolerance_search_unjitted)


def tolerances(
    kick: Kick,
    scenario: Scenario,
    model: AbstractModel | None = None,
    integrator: AbstractIntegrator | None = None,
    names: Sequence[str] | None = None,
    spans: dict[str, float] | None = None,
) -> dict[str, dict]:
    """How far each parameter alone may move, down and up, before the outcome changes.

    A scan of up to :data:`SCAN_POINTS` points outwards along each parameter (spaced
    quadratically, densest at the kick) brackets the first change of the whole flight's
    outcome, and :data:`BISECTIONS` bisections locate it (to ``span / SCAN_POINTS^2 /
    2^30``), the flights integrated by :func:`search_integrator`. A band of another outcome
    thinner than the scan's spacing there can be stepped over.

    Arguments:
        kick, scenario, model, integrator, names: as for :func:`jacobian`.
        spans: how far to search each parameter, user units (default
            :data:`TOLERANCE_SPAN`).

    Returns:
        ``{name: {"minus", "plus", "minus_outcome", "plus_outcome", "span", "unit"}}``:
        distances (user units, non-negative) to the nearest change below and above, and the
        outcome it changes to; ``None`` where the outcome does not change within ``span``
        (or the valid range of the parameter).
    """
    model = default_model(scenario) if model is None else model
    integrator = RK4() if integrator is None else integrator
    names = tuple(default_parameters(model) if names is None else names)
    check_names(names, model)
    spans = {**TOLERANCE_SPAN, **(spans or {})}
    integrator = search_integrator(integrator)
    kick = Kick(*(jnp.asarray(v, dtype=float) for v in kick))
    values = np.asarray(parameter_values(kick, model, names), float)
    arr = lambda v: jax.device_put(np.asarray(v, float))  # noqa: E731
    _, found, inner, outer, outer_code = _run(
        "sensitivity-tolerances", _tolerance_search_unjitted, _tolerance_search, arr(values),
        arr([spans[n] for n in names]), arr([PARAMETERS[n].lo for n in names]),
        arr([PARAMETERS[n].hi for n in names]), kick, model, scenario, integrator, names)
    found, inner, outer, outer_code = (np.asarray(a) for a in (found, inner, outer, outer_code))
    out = {}
    for i, name in enumerate(names):
        row = {"span": spans[name], "unit": PARAMETERS[name].unit}
        for side, lane in (("minus", 2 * i), ("plus", 2 * i + 1)):
            if found[lane]:
                row[side] = float(0.5 * abs(inner[lane] + outer[lane]))
                row[f"{side}_outcome"] = Outcome(int(outer_code[lane])).label
            else:
                row[side], row[f"{side}_outcome"] = None, None
        out[name] = row
    return out


class Sensitivity(NamedTuple):
    """A kick's sensitivities.

    Attributes:
        names: the parameters.
        values: their values at the kick, user units.
        outputs: :data:`OUTPUTS` at the kick.
        jacobian: ``(4, P)``, per user unit.
        outcome: the kick's outcome label.
        noise: the scale each parameter is ranked by, user units.
        effect_m: the goal-plane displacement of the crossing under that noise,
            ``hypot(dx/dp, dz/dp) * noise``, m (NaN where it never reaches the line).
        margin_effect_m: ``|d margin / dp| * noise``, m.
        rank: parameter indices, largest effect first.
        tolerances: :func:`tolerances`' result.
    """

    names: tuple[str, ...]
    values: np.ndarray
    outputs: np.ndarray
    jacobian: np.ndarray
    outcome: str
    noise: np.ndarray
    effect_m: np.ndarray
    margin_effect_m: np.ndarray
    rank: np.ndarray
    tolerances: dict


def sensitivity(
    kick: Kick,
    scenario: Scenario,
    model: AbstractModel | None = None,
    integrator: AbstractIntegrator | None = None,
    names: Sequence[str] | None = None,
    noise: dict[str, float] | None = None,
    spans: dict[str, float] | None = None,
) -> Sensitivity:
    """Jacobian, ranking under noise and tolerances of a kick.

    Arguments:
        kick, scenario, model, integrator, names: as for :func:`jacobian`.
        noise: the scale of each parameter, user units (default :data:`DEFAULT_NOISE`).
        spans: as for :func:`tolerances`.

    Returns:
        The :class:`Sensitivity`.
    """
    model = default_model(scenario) if model is None else model
    integrator = RK4() if integrator is None else integrator
    names = tuple(default_parameters(model) if names is None else names)
    outputs, jac = jacobian(kick, scenario, model, integrator, names)
    noise_scale = np.asarray([{**DEFAULT_NOISE, **(noise or {})}[n] for n in names], float)
    effect = np.hypot(jac[0], jac[1]) * noise_scale
    margin_effect = np.abs(jac[3]) * noise_scale
    key = np.where(np.isfinite(effect), effect, margin_effect)
    rank = np.argsort(-key, kind="stable")
    tol = tolerances(kick, scenario, model, integrator, names, spans)
    flight = _flight(kick, scenario, model, integrator)
    return Sensitivity(names, np.asarray(parameter_values(kick, model, names)), outputs, jac,
                       Outcome(int(flight.outcome)).label, noise_scale, effect, margin_effect,
                       rank, tol)


def to_dict(s: Sensitivity) -> dict:
    """The ``kickopt sensitivity --json`` content of a :class:`Sensitivity`."""
    def num(v):
        v = float(v)
        return v if math.isfinite(v) else None

    keys = [PARAMETERS[n].key for n in s.names]
    return {
        "outcome": s.outcome,
        "parameters": {k: num(v) for k, v in zip(keys, s.values, strict=True)},
        "outputs": {o: num(v) for o, v in zip(OUTPUTS, s.outputs, strict=True)},
        "jacobian": {o: {k: num(s.jacobian[i, j]) for j, k in enumerate(keys)}
                     for i, o in enumerate(OUTPUTS)},
        "noise": {k: float(v) for k, v in zip(keys, s.noise, strict=True)},
        "ranking": [{"parameter": keys[j], "crossing_shift_m": num(s.effect_m[j]),
                     "margin_shift_m": num(s.margin_effect_m[j])} for j in s.rank],
        "tolerances": {PARAMETERS[n].key: t for n, t in s.tolerances.items()},
    }
