"""Law 10 judgement: goal, woodwork, wide, over, short, blocked, and the signed margin."""

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import kickopt as ko

G = 9.81


def aimed_vacuum_kick(scenario, x, z, t=0.5):
    """A drag-free kick whose centre crosses y = 0 at (x, z) after t seconds."""
    x0, y0, z0 = (float(v) for v in scenario.ball_position_m)
    vx, vy, vz = (x - x0) / t, -y0 / t, (z - z0 + 0.5 * G * t * t) / t
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    # Azimuth from the line ball -> goal centre, positive (clockwise) towards +x.
    azimuth = math.atan2(-y0, -x0) - math.atan2(vy, vx)
    return ko.Kick(jnp.asarray(speed), jnp.asarray(math.asin(vz / speed)), jnp.asarray(azimuth))


@pytest.mark.parametrize(
    "x,z,expected",
    [
        (0.0, 1.0, ko.Outcome.GOAL),
        (3.50, 1.0, ko.Outcome.GOAL),  # 5 cm inside the post's clean-entry limit
        (-3.50, 2.30, ko.Outcome.GOAL),
        (3.95, 1.0, ko.Outcome.WIDE),  # past the post: wholly over the line beside the goal
        (0.5, 2.75, ko.Outcome.OVER),
        (5.5, 2.9, ko.Outcome.WIDE),
    ],
)
def test_law_10_outcomes_of_clean_paths(x, z, expected):
    # Paths that meet nothing on the way: the crossing is where the kick was aimed.
    scenario = ko.penalty()
    flight = ko.simulate(aimed_vacuum_kick(scenario, x, z), scenario, ko.Vacuum())
    assert float(flight.crossing_position_m[0]) == pytest.approx(x, abs=1e-9)
    assert float(flight.crossing_position_m[2]) == pytest.approx(z, abs=1e-9)
    first = float(flight.contact_t_s[0]) if int(flight.contact_count) else math.inf
    assert first > float(flight.crossing_t_s)
    assert ko.Outcome(int(flight.outcome)) is expected


@pytest.mark.parametrize(
    "x,z,expected,part",
    [
        (-3.85, 1.0, ko.Outcome.WOODWORK, 2),  # centre outside the face: off the post and out
        (0.5, 2.45, ko.Outcome.WOODWORK, 3),  # into the bar's face: back out
    ],
)
def test_frame_deflects_and_out_is_woodwork(x, z, expected, part):
    scenario = ko.penalty()
    flight = ko.simulate(aimed_vacuum_kick(scenario, x, z), scenario, ko.Vacuum())
    assert int(flight.contact_count) >= 1 and int(flight.contact_surface[0]) == part
    assert ko.Outcome(int(flight.outcome)) is expected
    assert float(flight.depth_past_line_m) < 0.0


@pytest.mark.parametrize(
    "x,z,margin",
    [(0.0, 1.0, 1.33), (3.50, 1.0, 0.05), (3.95, 1.0, -0.40), (0.0, 2.75, -0.42),
     (4.0, 2.7, -math.hypot(0.45, 0.37))],
)
def test_margin_is_signed_distance_to_the_clean_opening(x, z, margin):
    scenario = ko.penalty()
    flight = ko.simulate(aimed_vacuum_kick(scenario, x, z), scenario, ko.Vacuum())
    assert float(flight.margin_m) == pytest.approx(margin, abs=1e-9)


def test_short_kick_never_reaches_the_line():
    scenario = ko.penalty()
    flight = ko.simulate(ko.Kick.from_cli_units(4.0, 10.0, 0.0), scenario)
    assert ko.Outcome(int(flight.outcome)) is ko.Outcome.SHORT
    assert not bool(flight.crossed) and bool(flight.landed)
    # It rolls towards the goal and stops: the largest y it reached is where it stopped.
    assert ko.END_REASONS[int(flight.end_reason)] == "stopped"
    assert float(flight.margin_m) == pytest.approx(float(flight.end_position_m[1]), abs=1e-9)
    assert float(flight.margin_m) < 0
    assert float(flight.depth_past_line_m) == pytest.approx(float(flight.margin_m) - 0.11)


def test_wall_blocks_a_low_free_kick_and_a_high_one_clears_it():
    scenario = ko.free_kick("football", (0.0, -22.0), wall_players=4, wall_height_m=1.85)
    # The wall covers the near (right, +x) post's side: a low kick at the right post is
    # blocked, the same kick at the left post passes it on the side.
    low = ko.simulate(ko.Kick.from_cli_units(25.0, 6.0, 6.0), scenario)
    assert ko.Outcome(int(low.outcome)) is ko.Outcome.BLOCKED
    assert float(low.wall_clearance_m) < 0
    side = ko.simulate(ko.Kick.from_cli_units(25.0, 6.0, -4.0), scenario)
    assert float(side.wall_clearance_m) > 0
    assert ko.Outcome(int(side.outcome)) is not ko.Outcome.BLOCKED


def test_wall_geometry():
    # Square to the line to the goal centre, 9.15 m from the ball (Law 13), its outer end on
    # the line from the ball to the near post's centre (the keeper covers the rest).
    ball = np.array([6.0, -18.0])
    scenario = ko.free_kick("football", (6.0, -18.0), wall_players=5)
    wall = scenario.wall
    to_goal = -ball / np.linalg.norm(ball)
    normal = np.asarray(wall.normal)
    assert np.dot(normal, to_goal) == pytest.approx(1.0)
    centre = np.asarray(wall.centre_m)
    assert np.dot(centre - ball, to_goal) == pytest.approx(9.15)
    assert float(wall.half_width_m) == pytest.approx(1.25)
    tangent = np.array([-normal[1], normal[0]])
    ends = [centre - 1.25 * tangent, centre + 1.25 * tangent]
    post = np.array([3.66 + 0.06, -0.06])
    to_post = (post - ball) / np.linalg.norm(post - ball)
    cross = [abs(to_post[0] * (e - ball)[1] - to_post[1] * (e - ball)[0]) for e in ends]
    assert min(cross) == pytest.approx(0.0, abs=1e-9)
    # The other end lies towards the goal centre's line.
    inner = ends[int(np.argmax(cross))]
    assert abs(to_goal[0] * (inner - ball)[1] - to_goal[1] * (inner - ball)[0]) < max(cross)
    shifted = ko.free_kick("football", (6.0, -18.0), wall_players=5, wall_offset_m=0.5)
    assert float(shifted.wall.centre_m[0]) - centre[0] == pytest.approx(
        0.5 * abs(tangent[0]), abs=1e-9)


def test_futsal_goal_and_corner_positions():
    s = ko.futsal_penalty()
    assert float(s.goal_width_m) == 3.0 and float(s.ball_radius_m) == 0.1
    assert tuple(float(v) for v in s.ball_position_m) == (0.0, -6.0, 0.1)
    c = ko.corner("football", "right")
    flag = jnp.array([34.0, 0.0])
    assert float(jnp.linalg.norm(c.ball_position_m[:2] - flag)) < 1.0
    assert ko.corner("football", "left", 70.0).ball_position_m[0] < -34.5


def test_bad_scenarios_raise_one_line_errors():
    with pytest.raises(ValueError, match="out of play"):
        ko.spot("football", (0.0, 3.0))
    with pytest.raises(ValueError, match="overlaps the goal frame"):
        ko.spot("football", (3.70, -0.06, 1.0))  # inside the right post
    with pytest.raises(ValueError, match="wall"):
        ko.free_kick("football", (0.0, -8.0))
    with pytest.raises(ValueError, match="unknown preset"):
        ko.get_preset("rugby")


def _round_woodwork_distance(points, half=3.66, height=2.44, w=0.12):
    """Distance to round 12 cm posts and bar, written out in numpy (flat-ended cylinders)."""
    radius = 0.5 * w

    def cylinder(section, along, half_length):
        s = np.linalg.norm(section, axis=-1) - radius
        a = np.abs(along) - half_length
        inside = (s <= 0) & (a <= 0)
        return np.where(inside, np.maximum(s, a),
                        np.hypot(np.maximum(s, 0.0), np.maximum(a, 0.0)))

    post_z = 0.5 * (height + w)
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    right = cylinder(np.stack([x - (half + radius), y + radius], -1), z - post_z, post_z)
    left = cylinder(np.stack([x + (half + radius), y + radius], -1), z - post_z, post_z)
    bar = cylinder(np.stack([z - (height + radius), y + radius], -1), x, half + w)
    return np.stack([right, left, bar], -1)


def test_woodwork_distance_matches_brute_force_sampling():
    from kickopt._outcome import woodwork_distances

    scenario = ko.penalty()
    distances = eqx.filter_jit(woodwork_distances)  # one compile, not 30 op-by-op runs
    rng = np.random.default_rng(4)
    r, d = 0.11, 0.12
    for i in range(30):
        p = np.array([rng.uniform(-4.2, 4.2), 0.0, rng.uniform(0.1, 2.9)])
        v = np.array([rng.uniform(-15, 15), rng.uniform(1.5, 30), rng.uniform(-5, 5)])
        # Straight paths, then bent ones (gravity plus drag and Magnus of a fast ball).
        a = np.zeros(3) if i < 10 else np.array([rng.uniform(-8, 8), rng.uniform(-8, 0), -9.81])
        tau = np.linspace((-d - r) / v[1], r / v[1], 20001)[:, None]
        pts = p + tau * v + 0.5 * tau * tau * a
        brute = _round_woodwork_distance(pts).min(axis=0)
        got = np.asarray(distances(jnp.asarray(p), jnp.asarray(v), scenario, jnp.asarray(a)))
        np.testing.assert_allclose(got, brute, atol=2e-5)


def test_grazing_entry_path_is_bent_by_gravity():
    # A vacuum ball crossing at 5 deg to the line travels 3.8 m in the line's slab; the judged
    # path must be the parabola (exact in vacuum), not the tangent line.
    from kickopt._outcome import woodwork_distance

    scenario = ko.penalty()
    p = jnp.array([0.5, 0.0, 2.20])
    v = jnp.array([17.0 * math.cos(math.radians(5)), 17.0 * math.sin(math.radians(5)), -1.5])
    straight = float(woodwork_distance(p, v, scenario))
    bent = float(woodwork_distance(p, v, scenario, jnp.array([0.0, 0.0, -9.81])))
    # Going back in time the straight line overestimates the height, so it reaches the bar.
    assert straight < 0.11 < bent


def test_contact_free_goals_are_the_whole_flights_goals_before_any_contact():
    # Two models of one event: the contact-free flight judged at its goal-plane crossing
    # (what sweeps and P(goal) use) and the whole flight with its contacts. Where the whole
    # flight meets nothing before it crosses the line, both must call the same goals: an
    # in-swinger that crosses inside the post and drifts behind the line into the side
    # netting (39 m/s, 11.5 deg, azimuth 16 deg, sidespin 14 rev/s) was called "over".
    # Nothing is met until the whole ball is well past the line: a post's round back is met
    # just behind it (in off the post), which the contact-free flight cannot know.
    rng = np.random.default_rng(1)
    n = 255
    params = np.stack([rng.uniform(26, 40, n), np.radians(rng.uniform(10, 25, n)),
                       np.radians(rng.uniform(12, 20, n)), 2 * np.pi * rng.uniform(8, 16, n),
                       np.zeros(n), np.zeros(n)])
    graze = np.array([39.0, math.radians(11.5), math.radians(16.0), 2 * np.pi * 14.0, 0.0, 0.0])
    kicks = ko.Kick(*np.concatenate([params, graze[:, None]], axis=1))
    scenario = ko.corner()
    model = ko.default_model(scenario)
    whole = ko.simulate_batch(kicks, scenario, model, whole_flight=True)
    free = ko.simulate_batch(kicks, scenario, model, whole_flight=False)
    first_contact = np.where(np.asarray(whole.contact_count) > 0,
                             np.asarray(whole.contact_t_s)[:, 0], np.inf)
    vy = np.maximum(np.asarray(whole.crossing_velocity_mps)[:, 1], 1e-9)
    clear = np.asarray(whole.crossing_t_s) + 4 * scenario.ball_radius_m / vy
    before = np.asarray(whole.crossed) & (first_contact > clear)
    goal_whole = np.asarray(whole.outcome) == ko.Outcome.GOAL
    goal_free = np.asarray(free.outcome) == ko.Outcome.GOAL
    assert before.sum() > 50 and goal_whole[before].sum() > 10
    np.testing.assert_array_equal(goal_free[before], goal_whole[before])
    assert goal_free[-1] and goal_whole[-1]
