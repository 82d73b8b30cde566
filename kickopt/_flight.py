"""``simulate``: one kick in one scenario, judged per Law 10."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from ._integrate import RK4, AbstractIntegrator, Events, Solution
from ._kick import Kick, launch_direction, launch_state
from ._models import AbstractModel, Aero
from ._outcome import classify, classify_flight, opening_margin, wall_clearance
from ._presets import GRAVITY_MPS2, get_preset
from ._scenario import Scenario, program_key
from ._world import MAX_CONTACTS, WALL, World, wall_in_plane_distance


class Flight(NamedTuple):
    """A simulated kick. Fields are arrays (batched under ``vmap``).

    Attributes:
        outcome: :class:`Outcome` code, decided on the whole flight (contacts included).
        margin_m: signed distance of the goal-plane crossing inside the clean-entry opening
            (negative outside; for a ball that never reaches the plane, the largest y its
            centre reached, < 0), m.
        crossed: whether the ball centre reached the goal plane y = 0.
        crossing_t_s: time of that (first) crossing (NaN if none), s.
        crossing_position_m: ball centre there (NaN if none), m.
        crossing_velocity_mps: velocity there (NaN if none), m/s.
        speed_at_crossing_mps: speed there (NaN if none), m/s.
        wall_clearance_m: gap between the ball and the wall as it passes (+inf without one;
            negative, the overlap it would have had at its plane, when the wall blocked it), m.
        apex_t_s, apex_position_m: the top of the first arc (of a ball stopped or turned
            while still rising, by the wall, the net or the frame: where that happened).
        landed: whether the ball touched the ground.
        end_t_s, end_position_m: where the whole flight ended (``end_reason``).
        curl_m: sideways distance of the crossing (or end) point from the launch line,
            positive to the kicker's left, m.
        solution: the integrator's raw :class:`Solution` (samples included).
        end_reason: how the flight ended: :data:`kickopt._world.END_REASONS` code
            (t-max, stopped, in-net, out-of-play, contact-limit).
        depth_past_line_m: how far the whole ball got beyond the line's rear edge, the
            largest ``y - r`` of the ball centre: negative when it never wholly crossed, m.
        landing_t_s, landing_position_m: the first ground contact (NaN if none).
        goal_t_s: when the whole ball was first behind the line inside the goal (NaN if
            never), s.
        contact_count: contacts (bounces, frame, net, wall) in the flight.
        contact_t_s, contact_surface, contact_position_m, contact_velocity_in_mps,
        contact_velocity_out_mps, contact_spin_out_radps, contact_spin_in_radps: the contacts
            in order, fixed-size (the integrator's ``max_contacts``): times,
            :data:`kickopt._world.SURFACE_NAMES` codes (-1 unused), ball centre, velocity
            before and after, spin after and before (NaN unused).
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
    end_reason: Int[Array, ""]
    depth_past_line_m: Float[Array, ""]
    landing_t_s: Float[Array, ""]
    landing_position_m: Float[Array, 3]
    goal_t_s: Float[Array, ""]
    contact_count: Int[Array, ""]
    contact_t_s: Float[Array, " K"]
    contact_surface: Int[Array, " K"]
    contact_position_m: Float[Array, "K 3"]
    contact_velocity_in_mps: Float[Array, "K 3"]
    contact_velocity_out_mps: Float[Array, "K 3"]
    contact_spin_out_radps: Float[Array, "K 3"]
    contact_spin_in_radps: Float[Array, "K 3"]


def default_model(scenario: Scenario) -> Aero:
    """The ``aero`` model for the scenario's ball."""
    return Aero.for_ball(get_preset(scenario.preset).ball)


def world_for(scenario: Scenario, model: AbstractModel | None = None,
              max_contacts: int = MAX_CONTACTS) -> World:
    """What a flight in the scenario meets: its ground, frame, net, wall and touch lines.

    Arguments:
        scenario: the scenario.
        model: the flight model (its gravity acts on the ball on the ground).
        max_contacts: contacts recorded per flight (static).

    Returns:
        The :class:`kickopt._world.World`.
    """
    gravity = getattr(model, "gravity_mps2", GRAVITY_MPS2)
    return World(ball_radius_m=scenario.ball_radius_m, gravity_mps2=gravity,
                 surface=scenario.surface, frame=scenario.frame,
                 touch_line_x_m=0.5 * scenario.pitch_width_m, wall=scenario.wall,
                 max_contacts=max_contacts)


def flight_from_solution(
    sol: Solution, kick: Kick, scenario: Scenario, model: AbstractModel | None = None,
    whole_flight: bool = True,
) -> Flight:
    """Judge an integrated flight.

    Arguments:
        sol: the integrator's solution with the scenario's planes (goal plane first).
        kick: the kick (for the launch line).
        scenario: the scenario.
        model: the flight's model, for a contact-free flight: the path across the line
            (clean entry, woodwork) bends with the acceleration at the crossing
            (``sol.plane_rate``); without it that path is taken straight.
        whole_flight: whether ``sol`` is the whole flight (integrated with :func:`world_for`
            the scenario: the outcome is decided on the integrated path, contacts included)
            or a contact-free flight that ended at its first ground contact (the outcome
            from its goal-plane crossing, a goal only as a clean entry).

    Returns:
        The :class:`Flight`.
    """
    crossed = sol.plane_crossed[0]
    # Substitute finite values where there is no crossing: NaNs in the unused branch of a
    # `where` would poison gradients.
    state = jnp.where(crossed, sol.plane_state[0], sol.end_state)
    position, velocity = state[:3], state[3:6]
    r = scenario.ball_radius_m
    if scenario.wall is not None:
        wall_state = jnp.where(sol.plane_crossed[1], sol.plane_state[1], sol.end_state)
        gap = wall_clearance(wall_state[:3], scenario.wall, r)
        gap = jnp.where(sol.plane_crossed[1], gap, jnp.inf)
        # Blocked: the overlap the ball had with the wall's rectangle where it met it.
        hits = sol.contact_surface == WALL
        met = jnp.sum(jnp.where(hits[:, None], jnp.nan_to_num(sol.contact_position_m), 0.0),
                      axis=0)
        blocked_gap = wall_in_plane_distance(scenario.wall, met) - r
        gap = jnp.where(jnp.any(hits), jnp.minimum(blocked_gap, -1e-9), gap)
    else:
        gap = jnp.asarray(jnp.inf, state.dtype)
    margin = jnp.where(crossed, opening_margin(position[0], position[2], scenario),
                       jnp.minimum(sol.max_y_m, 0.0))
    h = launch_direction(scenario.ball_position_m, kick.azimuth_rad)
    offset = position[:2] - scenario.ball_position_m[:2]
    nan = jnp.nan
    from ._world import GOAL_SCORED

    apex_t, apex_position = sol.apex_t_s, sol.apex_state[:3]
    if whole_flight:
        outcome = classify_flight(sol, scenario)
        # Still rising when the first contact (or the end) came: the top is there.
        rising = (sol.apex_t_s == 0.0) & (kick.elevation_rad > 0.0) & (kick.speed_mps > 0.0)
        met = sol.contact_count > 0
        top_t = jnp.where(met, jnp.nan_to_num(sol.contact_t_s[0]), sol.end_t_s)
        top = jnp.where(met, jnp.nan_to_num(sol.contact_position_m[0]), sol.end_state[:3])
        apex_t = jnp.where(rising, top_t, apex_t)
        apex_position = jnp.where(rising, top, apex_position)
    else:
        # The integrator's rate at the crossing is the model's acceleration there.
        accel = None if model is None else jnp.where(crossed, sol.plane_rate[0][3:6], 0.0)
        outcome = classify(crossed, position, velocity, gap, scenario, accel)
        margin = jnp.where(crossed, margin, sol.end_state[1])
    return Flight(
        outcome=outcome,
        margin_m=margin,
        crossed=crossed,
        crossing_t_s=sol.plane_t_s[0],
        crossing_position_m=jnp.where(crossed, position, nan),
        crossing_velocity_mps=jnp.where(crossed, velocity, nan),
        speed_at_crossing_mps=jnp.where(crossed, jnp.linalg.norm(velocity), nan),
        wall_clearance_m=gap,
        apex_t_s=apex_t,
        apex_position_m=apex_position,
        landed=sol.landed,
        end_t_s=sol.end_t_s,
        end_position_m=sol.end_state[:3],
        curl_m=h[0] * offset[1] - h[1] * offset[0],
        solution=sol,
        end_reason=sol.end_reason,
        depth_past_line_m=sol.max_y_m - r,
        landing_t_s=sol.landing_t_s,
        landing_position_m=sol.landing_state[:3],
        goal_t_s=jnp.where(sol.decision == GOAL_SCORED, sol.line_t_s, nan),
        contact_count=sol.contact_count,
        contact_t_s=sol.contact_t_s,
        contact_surface=sol.contact_surface,
        contact_position_m=sol.contact_position_m,
        contact_velocity_in_mps=sol.contact_velocity_in_mps,
        contact_velocity_out_mps=sol.contact_velocity_out_mps,
        contact_spin_out_radps=sol.contact_spin_out_radps,
        contact_spin_in_radps=sol.contact_spin_in_radps,
    )


def simulate_unjitted(kick, scenario, model, integrator, save_samples=False,
                      whole_flight=True) -> Flight:
    """:func:`simulate` without its ``jit`` and defaults, to call inside one's own ``jit``.

    ``whole_flight=False`` integrates the contact-free flight instead: it ends at the first
    ground contact and scores only clean entries (no bounce, no frame, no net), at the cost
    of a flight without contacts (benchmarks/README.md, "Contacts"): what the solver plans
    on, and what its Monte Carlo, the sweeps and the sensitivities evaluate.
    """
    y0 = launch_state(kick, scenario.ball_position_m)
    world = world_for(scenario, model, integrator.max_contacts) if whole_flight else None
    events = Events(planes=scenario.planes, ground_z_m=scenario.ball_radius_m, world=world)
    sol = integrator.solve(model, y0, events, save_samples=save_samples)
    return flight_from_solution(sol, kick, scenario, model, whole_flight)


# One flight compiles with LLVM's optimisations off: its program is large (every event of
# the whole flight) and runs once, so compile time is what a user waits for. Measured on the
# default free kick (RK4, 10 ms steps; benchmarks/README.md, "Contacts"): 8.1 s -> 2.4 s to
# compile, 11 -> 16 ms to run. Batches (simulate_batch, sweeps) keep the full optimisation.
SINGLE_FLIGHT_COMPILER_OPTIONS = {"xla_backend_optimization_level": 0}


def _simulate(kick, scenario, model, integrator, save_samples=False) -> Flight:
    """:func:`simulate_unjitted` jitted as one flight's program."""
    from ._programs import filter_jit

    return filter_jit(simulate_unjitted, SINGLE_FLIGHT_COMPILER_OPTIONS)(
        kick, scenario, model, integrator, save_samples)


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
    return _simulate(kick, program_key(scenario), model, integrator, save_samples)

