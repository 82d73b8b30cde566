"""The kick for a target, verified: points by the point solver, regions by the region searches.

- A **point** (``X,Z``) is hit within 1 mm by :func:`kickopt.solve` (least effort, or the most
  robust kick on it); when no clean goal hits it, the clean goal nearest it is found too, so
  the caller can offer it.
- A **region** (a named target) is answered two ways. ``effort``: the clean goal nearest the
  exact point (:func:`kickopt._regions.nearest_clean_goal`, then hit exactly, with the least
  effort, by the point solver); it succeeds when that goal lies in the region. ``robust``:
  the kick most likely to score under the execution noise with its aim anywhere in the region
  (:func:`kickopt._regions.most_likely_goal`, started from the least-effort kick).

Every answer is verified with the caller's integrator (:func:`kickopt.verify`) and carries a
:class:`kickopt.SolveStatus`; nothing here reports a goal the simulation did not score.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ._evaluate import PARAMETERS, Noise
from ._integrate import AbstractIntegrator
from ._kick import Kick
from ._models import AbstractModel
from ._regions import (
    RegionResult,
    kick_parameters,
    most_likely_goal,
    nearest_clean_goal,
    spread_starts,
)
from ._scenario import Scenario
from ._solve import Bounds, SolveResult, SolveStatus, search_problem, solve, starting_kicks
from ._targets import Target, opening
from ._verify import Verification, verify

# How far inside the nearest clean goal (towards the region's middle) the point solver aims,
# in turn, until the verified kick is a clean goal: the region search resolves its barrier to
# about 2 mm.
PULL_IN_M = (0.003, 0.01, 0.03)
# The region searches' shooting RK4 step, s: within 0.1 mm of 10 ms steps at the goal line
# (the crisis and spin decay act over seconds), far below the execution noise they average
# over; the point solver then hits their answer at its own 0.1 s steps, checked by the
# caller's integrator.
REGION_STEP_S = 0.2
# Bisections of the segment from the exact point to the barrier search's answer: the nearest
# clean goal along it to 1/64 of its length.
BISECTIONS = 6
# A constraint "stops it getting closer" when its slack is below this, m.
BINDING_M = 0.02


class Answer(NamedTuple):
    """A verified kick for a target.

    Attributes:
        target: the target.
        prefer: ``"effort"`` or ``"robust"``.
        status: :class:`SolveStatus` of the verified kick (``SUCCESSFUL``: a clean goal on
            the target).
        kick: the kick (the best found, also when it fails).
        verification: its :class:`Verification` (flight, entry margin).
        search: the point solver's :class:`SolveResult` (iterations, ...), or ``None``.
        nearest_xz_m: the clean goal nearest the target's exact point (its crossing), where
            one was looked for, else ``None``.
        effort_kick: the least-effort kick onto ``nearest_xz_m`` (or onto the point), the
            reference a robust answer's trade-off is measured against, or ``None``.
        robust: the robust search's :class:`RegionResult`, or ``None``.
        limit: what keeps the answer from the exact point, or ``None`` where it is on it.
        explanation: where no clean goal was found, the verified kick that comes nearest to
            doing it (it reaches the exact point without a clean entry, say), else ``None``.
    """

    target: Target
    prefer: str
    status: SolveStatus
    kick: Kick
    verification: Verification
    search: SolveResult | None
    nearest_xz_m: tuple[float, float] | None
    effort_kick: Kick | None
    robust: RegionResult | None
    limit: str | None
    explanation: Verification | None

    @property
    def crossing_xz_m(self) -> tuple[float, float] | None:
        """The verified crossing point (x, z) of the planned (contact-free) path, m, or
        ``None``."""
        f = self.verification.planned
        if not bool(f.crossed):
            return None
        x, _, z = (float(v) for v in np.asarray(f.crossing_position_m))
        return x, z

    @property
    def distance_m(self) -> float:
        """Distance of the verified crossing from the target's exact point, m."""
        c = self.crossing_xz_m
        return math.inf if c is None else self.target.distance_m(*c)


def find_kick(
    scenario: Scenario,
    target: Target,
    model: AbstractModel,
    integrator: AbstractIntegrator,
    *,
    free: tuple[str, ...],
    fixed: Kick,
    bounds: Bounds,
    prefer: str,
    noise: Noise,
    clearance_m: float = 0.05,
    num_starts: int = 8,
    seed: int = 0,
    save_samples: bool = False,
) -> Answer:
    """The kick for a target, verified.

    Arguments:
        scenario, model, integrator: as for :func:`kickopt.simulate`.
        target: from :func:`kickopt.resolve_target`.
        free, fixed, bounds, noise, num_starts, seed: as for :func:`kickopt.solve`.
        prefer: ``"effort"`` or ``"robust"`` (see the module docstring).
        clearance_m: required gap over a free kick's wall, m.
        save_samples: keep the flight's samples (for plots).

    Returns:
        The :class:`Answer`.
    """
    wall = clearance_m if scenario.wall is not None else 0.0
    common = dict(free=free, fixed=fixed, bounds=bounds, noise=noise, clearance_m=wall,
                  num_starts=num_starts)

    def hit(point, how="effort", clean=True):
        result = solve(scenario, point, model, integrator, prefer=how,
                       entry_clearance_m=0.0 if clean else None, seed=seed, **common)
        return result, verify(result.kick, scenario, model, integrator, save_samples)

    def on_point(point, verification):
        return verification.status(Target("point", *point), scenario, wall)

    exact = (target.x_m, target.z_m)
    if not target.is_region:
        result, checked = hit(exact, prefer)
        status = checked.status(target, scenario, wall)
        if status == SolveStatus.SUCCESSFUL:
            return Answer(target, prefer, status, result.kick, checked, result, None,
                          result.kick if prefer == "effort" else None, None, None, None)
        status, explanation = _why(target, scenario, wall, status, hit)
        # The point is no clean goal: find the one nearest it (anywhere in the opening).
        near = _nearest(scenario, exact, opening(scenario), model, integrator, hit, on_point,
                        common)
        return Answer(target, prefer, status, result.kick, checked, result,
                      None if near is None else near[2], None, None, None, explanation)

    # A region: the least-effort clean goal nearest its exact point first.
    result, checked = hit(exact)
    nearest = exact
    if on_point(exact, checked) != SolveStatus.SUCCESSFUL:
        near = _nearest(scenario, exact, target.region, model, integrator, hit, on_point,
                        common)
        if near is not None:
            result, checked, nearest = near
        else:
            nearest = None
    effort_status = (checked.status(target, scenario, wall) if nearest is not None
                     else SolveStatus.MISSED)
    limit = None if nearest is None else _limit(checked, scenario, wall, result.kick, bounds,
                                                target, free)
    effort_kick = result.kick if nearest is not None else None
    explanation = None
    if nearest is None:
        effort_status, explanation = _why(target, scenario, wall, effort_status, hit)
    if prefer == "effort" or effort_status not in (SolveStatus.SUCCESSFUL,
                                                   SolveStatus.OUTSIDE_REGION):
        return Answer(target, "effort", effort_status, result.kick, checked, result, nearest,
                      effort_kick, None, limit, explanation)

    # Robust: the most likely goal aimed inside the region, started from the easiest one.
    centre = (0.5 * (target.region[0] + target.region[1]),
              0.5 * (target.region[2] + target.region[3]))
    problem, _ = search_problem(scenario, exact, model, integrator, region=target.region,
                                step_s=REGION_STEP_S, **common)
    others = starting_kicks(scenario, np.asarray(centre), np.asarray(problem.fixed),
                            np.asarray(problem.free), bounds, ROBUST_STARTS)
    first = kick_parameters(result.kick) if effort_status == SolveStatus.SUCCESSFUL else None
    starts = spread_starts(first, problem, np.asarray(others), ROBUST_STARTS)
    robust = most_likely_goal(problem, starts, seed)
    robust_checked = verify(robust.kick, scenario, model, integrator, save_samples)
    robust_status = robust_checked.status(target, scenario, wall)
    if robust_status == SolveStatus.SUCCESSFUL or effort_status != SolveStatus.SUCCESSFUL:
        return Answer(target, "robust", robust_status, robust.kick, robust_checked, None,
                      nearest, effort_kick, robust, None, None)
    # The robust search found nothing verified: the least-effort answer stands.
    return Answer(target, "effort", effort_status, result.kick, checked, result, nearest,
                  effort_kick, robust, limit, None)


ROBUST_STARTS = 4


def _why(target, scenario, wall, status, hit):
    """Why the exact point is no clean goal: ``(status, verification)`` of the least-effort
    kick that reaches it with the clean entry left out (``MISSED`` and ``None`` where no
    kick reaches it at all)."""
    exact = (target.x_m, target.z_m)
    point = Target("point", *exact)
    _, loose = hit(exact, clean=False)
    loose_status = loose.status(point, scenario, wall, clean=False)
    if loose_status == SolveStatus.MISSED:
        return SolveStatus.MISSED, loose
    if loose_status == SolveStatus.WALL:
        return SolveStatus.WALL, loose
    if float(loose.entry_margin_m) < 0.0:
        return SolveStatus.NOT_CLEAN, loose
    return (status if status != SolveStatus.SUCCESSFUL else SolveStatus.NOT_A_GOAL), loose


def _nearest(scenario, exact, region, model, integrator, hit, on_point, common):
    """The clean goal nearest ``exact`` inside ``region``: ``(result, verification, point)``
    of the least-effort kick onto it, or ``None`` where the region search found none."""
    problem, starts = search_problem(scenario, exact, model, integrator, region=region,
                                     step_s=REGION_STEP_S, **common)
    near = nearest_clean_goal(problem, starts)
    if not math.isfinite(float(near.score)):
        return None
    point = np.asarray(near.crossing_xz_m, dtype=float)
    middle = np.array([0.5 * (region[0] + region[1]), 0.5 * (region[2] + region[3])])
    inward = middle - point
    inward = inward / max(float(np.linalg.norm(inward)), 1e-9)
    found = None
    for pull in PULL_IN_M:
        aim = tuple(float(v) for v in point + pull * inward)
        result, checked = hit(aim)
        if on_point(aim, checked) == SolveStatus.SUCCESSFUL:
            found = result, checked, aim
            break
    if found is None:
        return None
    # The barrier search stops short of the true edge: bisect the segment from the exact
    # point (no clean goal) to the found one with the point solver.
    start, good = np.asarray(exact, dtype=float), np.asarray(found[2], dtype=float)
    lo, hi = 0.0, 1.0
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        aim = tuple(float(v) for v in start + mid * (good - start))
        result, checked = hit(aim)
        if on_point(aim, checked) == SolveStatus.SUCCESSFUL:
            hi, found = mid, (result, checked, aim)
        else:
            lo = mid
    return found


def _limit(checked: Verification, scenario: Scenario, wall: float, kick: Kick,
           bounds: Bounds, target: Target, free: tuple[str, ...]) -> str | None:
    """What keeps a clean goal from the exact point: a part of the frame, the wall, a bound."""
    crossing = checked.planned.crossing_position_m
    if not bool(checked.planned.crossed):
        return None
    x, _, z = (float(v) for v in np.asarray(crossing))
    if target.distance_m(x, z) < 5e-3:
        return None
    reasons = []
    if float(checked.entry_margin_m) < BINDING_M:
        reasons.append(f"the ball arrives at {checked.arrival_angle_deg():.0f} deg to the goal "
                       f"line and would clip {checked.nearest_part(scenario)} any closer")
    if scenario.wall is not None and float(checked.planned.wall_clearance_m) < wall + BINDING_M:
        reasons.append("the wall")
    p = kick_parameters(kick)
    lo, hi = np.asarray(bounds.lo), np.asarray(bounds.hi)
    near_bound = (np.minimum(p - lo, hi - p) < 0.01 * (hi - lo))
    flags = {"speed": "--max-speed", "elevation": "the elevation bound",
             "azimuth": "the azimuth bound", "sidespin": "--max-spin", "topspin": "--max-spin"}
    reasons += [flags[name] for name, at in zip(PARAMETERS, near_bound, strict=True)
                if at and name in free]
    return "; ".join(reasons) if reasons else "the region search's resolution"


def prefetch_find(scenario: Scenario, target: Target, model: AbstractModel,
                  integrator: AbstractIntegrator, *, free, fixed, bounds, prefer, noise,
                  clearance_m=0.05, num_starts=8, seed=0, save_samples=False) -> None:
    """Trace the programs :func:`find_kick` and the CLI's scoring will run and compile them
    in the background, each while the next is traced (CLI start-up; a no-op without the
    program cache). Arguments as for :func:`find_kick`."""
    from . import _programs
    from ._evaluate import goal_fractions

    if not _programs.enabled():
        return
    wall = clearance_m if scenario.wall is not None else 0.0
    common = dict(free=free, fixed=fixed, bounds=bounds, noise=noise, clearance_m=wall,
                  num_starts=num_starts)
    exact = (target.x_m, target.z_m)
    how = prefer if not target.is_region else "effort"
    with _programs.prefetching():
        solve(scenario, exact, model, integrator, prefer=how, seed=seed, **common)
    with _programs.prefetching():
        verify(Kick(*(0.0,) * 6), scenario, model, integrator, save_samples)
    if target.is_region and prefer == "robust":
        problem, starts = search_problem(scenario, exact, model, integrator,
                                         region=target.region, step_s=REGION_STEP_S, **common)
        with _programs.prefetching():
            most_likely_goal(problem, np.asarray(starts)[:ROBUST_STARTS], seed)
    with _programs.prefetching():
        goal_fractions(fixed, scenario, model, noise, num_samples=1)
