"""``simulate``: one kick in one scenario, judged per Law 10."""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from ._integrate import RK4, AbstractIntegrator, Events, Solution
from ._kick import Kick, launch_direction, launch_state
from ._models import AbstractModel, Aero
from ._outcome import classify, opening_margin, wall_clearance
from ._presets import get_preset
from ._scenario import Scenario


class Flight(NamedTuple):
    """A simulated kick. Fields are arrays (batched under ``vmap``).

    Attributes:
        outcome: :class:`Outcome` code.
        margin_m: signed distance of the goal-plane crossing inside the clean-entry opening
            (negative outside; when the ball falls short, the landing point's y < 0), m.
        crossed: whether the ball centre reached the goal plane y = 0 before landing.
        crossing_t_s: time of that crossing (NaN if none), s.
        crossing_position_m: ball centre there (NaN if none), m.
        crossing_velocity_mps: velocity there (NaN if none), m/s.
        speed_at_crossing_mps: speed there (NaN if none), m/s.
        wall_clearance_m: gap between the ball and the wall as it passes (+inf without one), m.
        apex_t_s, apex_position_m: the highest point.
        landed: whether the ball reached the ground before ``t_max``.
        end_t_s, end_position_m: landing (or ``t_max``) time and ball centre.
        curl_m: sideways distance of the crossing (or end) point from the launch line,
            positive to the kicker's left, m.
        solution: the integrator's raw :class:`Solution` (samples included).
    """

    outcome: Int[Array, ""]
    margin_m: Float[Array, ""]
    crossed: Bool[Array, ""]
    crossing_t_s: Float[Array, ""]
    crossing_position_m: Float[Array, 3]
    crossing_velocity_mps: Float[Array, 3]
    speed_at_crossing_mps: Float[Array, ""]
    wall_clearance_m: Float[Array, ""]
    apex_t_s: Float[Array, ""]
    apex_position_m: Float[Array, 3]
    landed: Bool[Array, ""]
    end_t_s: Float[Array, ""]
    end_position_m: Float[Array, 3]
    curl_m: Float[Array, ""]
    solution: Solution


def default_model(scenario: Scenario) -> Aero:
    """The ``aero`` model for the scenario's ball."""
    return Aero.for_ball(get_preset(scenario.preset).ball)


def flight_from_solution(
    sol: Solution, kick: Kick, scenario: Scenario, model: AbstractModel | None = None
) -> Flight:
    """Judge an integrated flight.

    Arguments:
        sol: the integrator's solution with the scenario's planes (goal plane first).
        kick: the kick (for the launch line).
        scenario: the scenario.
        model: the flight's model; given, the path across the line (Law 10 and woodwork
            checks) bends with the acceleration at the crossing (``sol.plane_rate``),
            without it the path there is taken straight.

    Returns:
        The :class:`Flight`.
    """
    crossed = sol.plane_crossed[0]
    # Substitute finite values where there is no crossing: NaNs in the unused branch of a
    # `where` would poison gradients.
    state = jnp.where(crossed, sol.plane_state[0], sol.end_state)
    position, velocity = state[:3], state[3:6]
    # The integrator's rate at the crossing is the model's acceleration there: no further
    # evaluation of the model in the program.
    accel = None if model is None else jnp.where(crossed, sol.plane_rate[0][3:6], 0.0)
    if scenario.wall is not None:
        wall_state = jnp.where(sol.plane_crossed[1], sol.plane_state[1], sol.end_state)
        gap = wall_clearance(wall_state[:3], scenario.wall, scenario.ball_radius_m)
        gap = jnp.where(sol.plane_crossed[1], gap, jnp.inf)
    else:
        gap = jnp.asarray(jnp.inf, state.dtype)
    margin = jnp.where(
        crossed, opening_margin(position[0], position[2], scenario), sol.end_state[1]
    )
    h = launch_direction(scenario.ball_position_m, kick.azimuth_rad)
    offset = position[:2] - scenario.ball_position_m[:2]
    nan = jnp.nan
    return Flight(
        outcome=classify(crossed, position, velocity, gap, scenario, accel),
        margin_m=margin,
        crossed=crossed,
        crossing_t_s=sol.plane_t_s[0],
        crossing_position_m=jnp.where(crossed, position, nan),
        crossing_velocity_mps=jnp.where(crossed, velocity, nan),
        speed_at_crossing_mps=jnp.where(crossed, jnp.linalg.norm(velocity), nan),
        wall_clearance_m=gap,
        apex_t_s=sol.apex_t_s,
        apex_position_m=sol.apex_state[:3],
        landed=sol.landed,
        end_t_s=sol.end_t_s,
        end_position_m=sol.end_state[:3],
        curl_m=h[0] * offset[1] - h[1] * offset[0],
        solution=sol,
    )


def simulate_unjitted(kick, scenario, model, integrator, save_samples=False) -> Flight:
    """:func:`simulate` without its ``jit`` and defaults, to call inside one's own ``jit``."""
    y0 = launch_state(kick, scenario.ball_position_m)
    events = Events(planes=scenario.planes, ground_z_m=scenario.ball_radius_m)
    sol = integrator.solve(model, y0, events, save_samples=save_samples)
    return flight_from_solution(sol, kick, scenario, model)


_simulate = eqx.filter_jit(simulate_unjitted)


def simulate(
    kick: Kick,
    scenario: Scenario,
    model: AbstractModel | None = None,
    integrator: AbstractIntegrator | None = None,
    *,
    save_samples: bool = False,
) -> Flight:
    """Simulate one kick (or a batch under ``jax.vmap``) and judge it.

    Jitted; differentiable with ``jax.grad``/``jax.jacfwd`` through the crossing point and
    the margin (for ``jacfwd`` with diffrax use ``Diffrax(adjoint=diffrax.ForwardMode())``).

    Arguments:
        kick: the kick, SI units.
        scenario: where it is kicked from and at which goal.
        model: ball-flight model (default: ``aero`` for the scenario's ball).
        integrator: ``RK4()`` (default) or ``Diffrax()``.
        save_samples: keep trajectory samples in ``flight.solution`` (for plots).

    Returns:
        The :class:`Flight`.
    """
    kick = Kick(*(jnp.asarray(v, dtype=float) for v in kick))
    model = default_model(scenario) if model is None else model
    integrator = RK4() if integrator is None else integrator
    return _simulate(kick, scenario, model, integrator, save_samples)

