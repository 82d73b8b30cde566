"""Verification of a solved kick: simulated with the caller's integrator and judged per Law 10,
in one compiled program with the measure of how cleanly it enters."""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import _programs
from ._arrays import as_array
from ._entry import entry_rooms
from ._flight import SINGLE_FLIGHT_COMPILER_OPTIONS, Flight, simulate_unjitted
from ._integrate import AbstractIntegrator
from ._kick import Kick
from ._models import AbstractModel
from ._outcome import Outcome
from ._scenario import Scenario
from ._solve import SolveStatus
from ._targets import Target

# The verified entry may fall this far short of the required margin (the search aims 5 mm
# beyond it; the caller's integrator differs from the search's by micrometres).
ENTRY_TOLERANCE_M = 1e-4
WALL_TOLERANCE_M = 1e-6
# Parts of the frame in the order of kickopt._entry.entry_rooms.
ROOM_NAMES = ("post line", "bar", "right post", "left post", "bar")


class Verification(NamedTuple):
    """A kick as :func:`kickopt.simulate` judges it, and as the solver planned it.

    Attributes:
        flight: the whole flight (contacts included), as :func:`kickopt.simulate` judges it:
            its outcome is the kick's.
        entry_margin_m: least room between the ball and the frame while it enters (negative:
            it touches a post or the bar, or misses the opening), m, on the contact-free
            path; ``-inf`` without a crossing.
        entry_rooms_m: the room to each part of the frame (:data:`ROOM_NAMES`), m.
        planned: the contact-free flight (``whole_flight=False``) the solver plans on: its
            crossing is where the kick was aimed, a post or the bar in the way or not.
    """

    flight: Flight
    entry_margin_m: Float[Array, ""]
    entry_rooms_m: Float[Array, " 5"]
    planned: Flight

    def status(self, target: Target, scenario: Scenario, wall_clearance_m: float,
               clean: bool = True) -> SolveStatus:
        """Whether the kick does what was asked: hits the target (within 1 mm, or inside the
        region), clears the wall, enters cleanly (when ``clean``) and scores.

        Arguments:
            target: the target.
            scenario: the kick's scenario.
            wall_clearance_m: required gap over/around the wall, m.
            clean: whether a clean entry is required.
        """
        f = self.planned
        if not bool(f.crossed):
            return SolveStatus.MISSED
        x, _, z = (float(v) for v in np.asarray(f.crossing_position_m))
        if not target.contains(x, z):
            return SolveStatus.OUTSIDE_REGION if target.is_region else SolveStatus.MISSED
        if scenario.wall is not None and float(f.wall_clearance_m) < (wall_clearance_m
                                                                        - WALL_TOLERANCE_M):
            return SolveStatus.WALL
        if clean and float(self.entry_margin_m) < -ENTRY_TOLERANCE_M:
            return SolveStatus.NOT_CLEAN
        if int(self.flight.outcome) != Outcome.GOAL:
            return SolveStatus.NOT_A_GOAL
        return SolveStatus.SUCCESSFUL

    def nearest_part(self, scenario: Scenario) -> str:
        """The part of the frame the ball comes closest to while it enters ("the far post",
        "the bar", ...), seen from the kick's spot."""
        index = int(np.argmin(np.asarray(self.entry_rooms_m)))
        name = ROOM_NAMES[index]
        if name in ("right post", "left post", "post line"):
            x = float(np.asarray(self.planned.crossing_position_m)[0])
            right = name == "right post" or (name == "post line" and x > 0)
            ball_x = float(np.asarray(scenario.ball_position_m)[0])
            if abs(ball_x) > 0.5:
                near = (ball_x > 0) == right
                return "the near post" if near else "the far post"
            return "the right post" if right else "the left post"
        return "the bar"

    def arrival_angle_deg(self) -> float:
        """Angle between the ball's path and the goal line where it crosses, deg."""
        v = np.asarray(self.planned.crossing_velocity_mps)
        return math.degrees(math.atan2(v[1], abs(v[0])))


def verify(kick: Kick, scenario: Scenario, model: AbstractModel,
           integrator: AbstractIntegrator, save_samples: bool = False) -> Verification:
    """Simulate a solved kick and measure how cleanly it enters, in one compiled program.

    Arguments:
        kick: the kick.
        scenario, model, integrator: as for :func:`kickopt.simulate`.
        save_samples: keep trajectory samples (for plots).

    Returns:
        The :class:`Verification`.
    """
    kick = Kick(*(as_array(v, float) for v in kick))
    return _programs.call("verify", _verify, kick, scenario, model, integrator, save_samples,
                          compiler_options=SINGLE_FLIGHT_COMPILER_OPTIONS)


def prefetch_verify(scenario: Scenario, model: AbstractModel, integrator: AbstractIntegrator,
                    save_samples: bool = False) -> None:
    """Compile :func:`verify`'s program in the background (CLI start-up; see
    :func:`kickopt._programs.prefetch`)."""
    if _programs.enabled():
        with _programs.prefetching():
            verify(Kick(*(0.0,) * 6), scenario, model, integrator, save_samples)


def _verify(kick, scenario, model, integrator, save_samples):
    flight = simulate_unjitted(kick, scenario, model, integrator, save_samples)
    planned = simulate_unjitted(kick, scenario, model, integrator, whole_flight=False)
    sol = planned.solution
    state = jnp.where(sol.plane_crossed[0], sol.plane_state[0], sol.end_state)
    rate = jnp.where(sol.plane_crossed[0], sol.plane_rate[0], 0.0)
    rooms = entry_rooms(state[:3], state[3:6], scenario, rate[3:6])
    rooms = jnp.where(planned.crossed, rooms, -jnp.inf)
    return Verification(flight, jnp.min(rooms), rooms, planned)
