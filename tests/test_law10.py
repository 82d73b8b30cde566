"""Law 10 on the whole flight: the reported kicks, and goal exactly when an independent check
of the densely sampled path says the whole ball was behind the line inside the goal."""

import dataclasses

import numpy as np
import pytest

import kickopt as ko
from kickopt._world import BAR, GROUND, WALL

# The kicks a user reported (issue "Law 10 on the whole flight").
SKID_PENALTY = (25.0, 1.0, 5.0, 0.0)
GRAZING_CORNERS = [("right", 70.0, (16.0, 20.0, 5.0, 4.0)),
                   ("left", 68.0, (33.726, 14.568, -5.166, -10.608))]


def test_a_penalty_that_skids_in_off_the_grass_is_a_goal():
    scenario = ko.penalty()
    flight = ko.simulate(ko.Kick.from_cli_units(*SKID_PENALTY), scenario)
    assert ko.Outcome(int(flight.outcome)) is ko.Outcome.GOAL
    assert int(flight.contact_surface[0]) == GROUND
    assert float(flight.contact_position_m[0, 1]) < -8.0  # it landed 8.8 m out
    assert float(flight.crossing_position_m[2]) == pytest.approx(0.11)  # on the ground
    assert float(flight.depth_past_line_m) > 0.0
    assert ko.END_REASONS[int(flight.end_reason)] == "in-net"


@pytest.mark.parametrize("side,width,kick", GRAZING_CORNERS, ids=["right", "left"])
def test_grazing_corners_are_not_goals(side, width, kick):
    scenario = ko.corner(side=side, pitch_width_m=width)
    flight = ko.simulate(ko.Kick.from_cli_units(*kick), scenario)
    # Its centre does cross y = 0, 27 m out along the line, with v_y near zero ...
    assert bool(flight.crossed) and abs(float(flight.crossing_position_m[0])) > 20.0
    # ... but the whole ball never passes the line, there or anywhere.
    assert float(flight.depth_past_line_m) < 0.0
    assert ko.Outcome(int(flight.outcome)) is not ko.Outcome.GOAL


def test_a_blocked_free_kick_reports_nothing_beyond_the_wall():
    scenario = ko.free_kick(position_m=(-5.0, -22.0))
    flight = ko.simulate(ko.Kick.from_cli_units(25.0, 15.0, 0.0), scenario, save_samples=True)
    assert ko.Outcome(int(flight.outcome)) is ko.Outcome.BLOCKED
    assert not bool(flight.crossed) and not bool(flight.landed)
    assert int(flight.contact_surface[0]) == WALL
    wall = scenario.wall
    normal, centre = np.asarray(wall.normal), np.asarray(wall.centre_m)
    ahead = lambda p: (np.asarray(p)[..., :2] - centre) @ normal  # noqa: E731
    # It stops with its surface on the wall's face, and no sample lies beyond it.
    assert ahead(flight.end_position_m) == pytest.approx(-0.11, abs=1e-6)
    t = np.asarray(flight.solution.sample_t_s)
    samples = np.asarray(flight.solution.samples)[np.isfinite(t)]
    assert np.all(ahead(samples) <= -0.11 + 1e-6)
    assert float(flight.wall_clearance_m) < 0.0


def test_a_ball_off_the_bar_into_the_back_of_the_wall_hit_the_woodwork():
    # Off the underside of the bar, down onto the grass and back out into the wall's back
    # (a kick found in a free-kick sweep): its outcome is the woodwork it met first, not the
    # wall that stopped it afterwards.
    flight = ko.simulate(ko.Kick.from_cli_units(27.82466, 15.81108, -5.60050, -9.28327),
                         ko.free_kick())
    surfaces = [int(s) for s in np.asarray(flight.contact_surface) if s >= 0]
    assert surfaces[0] == BAR and surfaces[-1] == WALL
    times = np.asarray(flight.contact_t_s)[: len(surfaces)]
    assert np.all(np.diff(times) > 0.0)
    assert ko.Outcome(int(flight.outcome)) is ko.Outcome.WOODWORK


def test_a_hop_over_the_line_after_a_bounce_is_judged_where_it_crosses():
    # A low in-swinging corner bounces three times along the goal mouth and hops over the
    # line 2.7 m from the centre, then into the side netting from inside: a goal. On a
    # 250 ms step (as a sweep chooses for 1 mm) the hop's ground contact and the line fall in
    # one step; ordered by a root estimate stuck at the ground's chord, the ground came
    # first, the line was met late where the ball landed, 3.78 m out, and the goal was wide.
    kick, scenario = ko.Kick.from_cli_units(31.0, 10.5, 16.0, 14.0), ko.corner()
    for step in (0.25, 0.01):
        flight = ko.simulate(kick, scenario, integrator=ko.RK4(step_s=step))
        assert ko.Outcome(int(flight.outcome)) is ko.Outcome.GOAL, step
        line = np.asarray(flight.solution.line_state)
        assert line[1] == pytest.approx(float(scenario.ball_radius_m), abs=1e-9)
        assert line[0] == pytest.approx(2.693, abs=5e-3)


def _scenarios():
    """Every scenario (corners both sides, free kicks left and right, the penalties); the
    football ones without a wall share one name so that they share one compiled program."""
    def named(s):
        return dataclasses.replace(s, name="property")

    return [
        ("corner-left", named(ko.corner(side="left"))),
        ("corner-right", named(ko.corner(side="right"))),
        ("penalty", named(ko.penalty())),
        ("free-kick", ko.free_kick(position_m=(-6.0, -21.0), wall_players=3)),
        ("futsal-penalty", named(ko.futsal_penalty())),
        ("futsal-second-penalty", named(ko.futsal_second_penalty())),
    ]


def _dense_in_goal(flight, scenario, per_step=8):
    """Independent check (numpy): is the densely sampled centre path ever wholly behind the
    line (y >= r) inside the goal (between the side netting, under its roof)?

    The path between consecutive samples (each integrator step and event) is the cubic
    Hermite interpolant of their positions and velocities, except into a contact (where the
    velocity jumps) where it is the chord. Returns, per flight, the largest ``y - r`` reached
    inside the goal (``-inf`` if never inside it).
    """
    t = np.asarray(flight.solution.sample_t_s)
    y = np.asarray(flight.solution.samples)
    n, steps = t.shape
    r = float(scenario.ball_radius_m)
    frame = scenario.frame
    side, roof = float(frame.side_net_x_m), float(frame.roof_z_m)
    # Segments from each sample to the next (the first from the launch point, as a chord).
    start = np.broadcast_to(np.asarray(scenario.ball_position_m), (n, 1, 3))
    p0 = np.concatenate([start, y[:, :-1, :3]], axis=1)
    v0 = np.concatenate([np.full((n, 1, 3), np.nan), y[:, :-1, 3:6]], axis=1)
    t0 = np.concatenate([np.zeros((n, 1)), t[:, :-1]], axis=1)
    p1, v1, dt = y[:, :, :3], y[:, :, 3:6], (t - t0)
    contacts = np.asarray(flight.contact_t_s)
    into_contact = np.any(np.abs(t[..., None] - contacts[:, None, :]) < 1e-12, axis=-1)
    # Only segments that come within a step's travel of the goal can reach y >= r in it.
    near = np.isfinite(t) & (np.maximum(p0[..., 1], p1[..., 1]) > r - 2.0)
    i, j = np.nonzero(near)
    p0, v0, p1, v1, dt = p0[i, j], v0[i, j], p1[i, j], v1[i, j], dt[i, j][:, None]
    chord = (into_contact[i, j] | ~np.all(np.isfinite(v0), axis=-1))[:, None]
    best = np.full(n, -np.inf)
    for s in np.linspace(0.0, 1.0, per_step + 1):
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        hermite = h00 * p0 + h10 * dt * np.nan_to_num(v0) + h01 * p1 + h11 * dt * v1
        p = np.where(chord, (1 - s) * p0 + s * p1, hermite)
        inside = (np.abs(p[:, 0]) < side) & (p[:, 2] < roof)
        np.maximum.at(best, i, np.where(inside, p[:, 1] - r, -np.inf))
    # A ball placed in the goal.
    p = np.asarray(scenario.ball_position_m)
    if abs(p[0]) < side and p[2] < roof:
        best = np.maximum(best, p[1] - r)
    return best


def test_goal_exactly_when_the_whole_ball_was_behind_the_line_inside_the_goal():
    # 50 ms steps to 2.5 s: the check is of the decision on the integrated path, which the
    # dense check samples from the same steps (the suite's time budget).
    integrator = ko.RK4(step_s=0.05, t_max_s=2.5)
    rng = np.random.default_rng(2024)
    checked = goals = 0
    for name, scenario in _scenarios():
        n = 8_000
        kicks = ko.Kick.from_cli_units(rng.uniform(5.0, 38.0, n), rng.uniform(-15.0, 45.0, n),
                                       rng.uniform(-35.0, 35.0, n), rng.uniform(-15.0, 15.0, n),
                                       rng.uniform(-10.0, 10.0, n), np.zeros(n))
        if name.startswith("corner"):  # the reported grazing corners, in their scenario
            side = name.split("-")[1]
            extra = [k for s, w, k in GRAZING_CORNERS if s == side and w == 68.0]
            for k in extra:
                kicks = ko.Kick(*(np.append(a, b) for a, b in
                                  zip(kicks, ko.Kick.from_cli_units(*k), strict=False)))
        flights = ko.simulate_batch(kicks, scenario, None, integrator, save_samples=True)
        outcome = np.asarray(flights.outcome)
        depth = _dense_in_goal(flights, scenario)
        # Clear cases either way (the dense check samples the path to within a micrometre
        # of where the integrator locates the line; blocked kicks never get there).
        clear = np.abs(depth) > 1e-5
        goal = outcome == ko.Outcome.GOAL
        wrong = clear & (goal != (depth > 0.0))
        assert not np.any(wrong), (name, np.flatnonzero(wrong)[:5], depth[wrong][:5])
        checked += int(clear.sum())
        goals += int(goal.sum())
        # The integrator's own depth agrees with the path's where the ball got inside.
        inside = np.isfinite(depth) & goal
        np.testing.assert_allclose(np.asarray(flights.depth_past_line_m)[inside] >= depth[inside]
                                   - 1e-6, True)
    assert checked >= 45_000 and goals > 500
