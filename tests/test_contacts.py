"""Contacts: the impulse map against closed forms, the surfaces against their standards, the
posts and bar against drag-free geometry, and derivatives through a bounce."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import G, aimed_vacuum_kick, kick_with_velocity, vacuum_path

import kickopt as ko
from kickopt._contacts import INERTIA_RATIO
from kickopt._frame import FRAME_FRICTION_RANGE, FRAME_RESTITUTION_RANGE
from kickopt._world import BAR, GROUND, RIGHT_POST

R = 0.11


def _energy(v, w):
    # Kinetic energy per unit mass, translation and rotation (I = alpha m r^2).
    return 0.5 * np.sum(v * v, -1) + 0.5 * INERTIA_RATIO * R * R * np.sum(w * w, -1)


def test_bounce_never_creates_energy_and_scales_the_normal_speed():
    rng = np.random.default_rng(0)
    n = 20000
    normal = rng.normal(size=(n, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    v = rng.normal(scale=15.0, size=(n, 3))
    v -= (np.abs(np.sum(v * normal, 1)) + 0.1)[:, None] * normal  # approaching the surface
    w = rng.normal(scale=60.0, size=(n, 3))
    e, mu, ex = rng.uniform(0, 1, n), rng.uniform(0, 1.2, n), rng.uniform(0, 1, n)
    v2, w2 = jax.vmap(lambda *a: ko.bounce(*a[:3], R, *a[3:]))(
        *(jnp.asarray(a) for a in (v, w, normal, e, mu, ex)))
    v2, w2 = np.asarray(v2), np.asarray(w2)
    assert np.all(_energy(v2, w2) <= _energy(v, w) * (1 + 1e-12))
    np.testing.assert_allclose(np.sum(v2 * normal, 1), -e * np.sum(v * normal, 1), rtol=1e-12,
                               atol=1e-12)


def test_bounce_slides_at_low_angles_and_grips_at_steep_ones():
    up = jnp.asarray([0.0, 0.0, 1.0])
    e, mu = 0.6, 0.6
    # 10 deg, no spin: slides throughout; friction takes mu (1 + e) |v_n| off v_x.
    v = jnp.asarray([20.0 * math.cos(math.radians(10)), 0.0, -20.0 * math.sin(math.radians(10))])
    v2, w2 = ko.bounce(v, jnp.zeros(3), up, R, e, mu, 0.0)
    assert float(v2[0]) == pytest.approx(float(v[0]) + mu * (1 + e) * float(v[2]), rel=1e-12)
    assert float(v2[0]) > float(w2[1]) * R  # still sliding: the contact point moves forward
    # 60 deg: grips; with e_x = 0 the contact point leaves at rest (rolls out), with e_x = 0.3
    # its slip is reversed to -0.3 of what it was.
    v = jnp.asarray([10.0 * math.cos(math.radians(60)), 0.0, -10.0 * math.sin(math.radians(60))])
    for ex in (0.0, 0.3):
        v2, w2 = ko.bounce(v, jnp.zeros(3), up, R, e, mu, ex)
        slip_after = float(v2[0]) - R * float(w2[1])
        assert slip_after == pytest.approx(-ex * float(v[0]), abs=1e-12)


def test_backspin_shortens_the_bounce_and_topspin_lengthens_it():
    up = jnp.asarray([0.0, 0.0, 1.0])
    v = jnp.asarray([12.0, 0.0, -6.0])
    out = {}
    for name, spin in (("back", -60.0), ("none", 0.0), ("top", 60.0)):
        # Topspin of a ball moving along +x is about z x x = +y (it rolls with omega_y > 0).
        v2, w2 = ko.bounce(v, jnp.asarray([0.0, spin, 0.0]), up, R, 0.6, 0.6, 0.0)
        out[name] = (float(v2[0]), float(w2[1]))
        slip = 12.0 - R * spin  # of the contact point, forwards
        grip = INERTIA_RATIO / (1 + INERTIA_RATIO) * slip  # the impulse that stops it
        if grip <= 0.6 * 1.6 * 6.0:  # within friction: grips and leaves rolling (e_x = 0)
            assert float(v2[0]) == pytest.approx(R * float(w2[1]), abs=1e-9)
        else:  # slides throughout: friction takes mu (1 + e) |v_n|
            assert float(v2[0]) == pytest.approx(12.0 - 0.6 * 1.6 * 6.0, abs=1e-9)
    # The distance to the next landing (v_z is the same: e v_n) follows v_x.
    assert out["back"][0] < out["none"][0] < out["top"][0]
    # Friction turns the spin towards rolling forwards: the backspin is reversed, and the
    # topspin (slower than rolling here, 60 < 12 / 0.11 rad/s) raised.
    assert out["back"][1] > 0.0 and out["top"][1] > 60.0


def _drop_rebound(surface, preset="football", height_m=2.0, t_max=4.0):
    """Rebound height of the ball's bottom after a drop of its bottom from ``height_m``."""
    r = ko.get_preset(preset).ball.radius_m
    scenario = ko.spot(preset, (0.0, -20.0, height_m + r), surface=surface)
    flight = ko.simulate(ko.Kick(0.0, 0.0, 0.0), scenario, integrator=ko.RK4(t_max_s=t_max),
                         save_samples=True)
    t = np.asarray(flight.solution.sample_t_s)
    z = np.asarray(flight.solution.samples)[:, 2]
    first, second = (float(v) for v in flight.contact_t_s[:2])
    between = np.isfinite(t) & (t > first) & (t < second)
    return float(z[between].max()) - r, flight


def test_turf_meets_the_fifa_quality_programme():
    # Vertical rebound: dropped from 2.00 m (its bottom), rebounds 0.60-0.85 m.
    rebound, flight = _drop_rebound("turf")
    assert 0.60 <= rebound <= 0.85
    assert ko.END_REASONS[int(flight.end_reason)] == "stopped"
    assert int(flight.contact_surface[0]) == GROUND
    # Rolled at 3.4 m/s (the ramp's exit speed, rolling): stops after 4-8 m; the preset's
    # deceleration was set from the closed form with the model's drag, which the integrated
    # roll reproduces to a centimetre.
    scenario = ko.spot("football", (0.0, -30.0), surface="turf")
    roll = ko.Kick.from_cli_units(3.4, 0.0, 0.0, 0.0, 3.4 / R / (2 * math.pi))
    flight = ko.simulate(roll, scenario, save_samples=True)  # (the drop's program)
    distance = float(flight.end_position_m[1]) + 30.0
    assert 4.0 <= distance <= 8.0
    assert distance == pytest.approx(6.0, abs=0.01)
    assert ko.END_REASONS[int(flight.end_reason)] == "stopped"
    # It rolled all the way (no skid, no bounce): one ground contact at launch.
    assert int(flight.contact_count) == 1


def test_grass_and_futsal_court_meet_their_sources():
    # Natural turf, 3 m drop: 31.7-44.4 % rebound resilience (Baker 1990).
    rebound, _ = _drop_rebound("grass", height_m=3.0)
    assert 0.317 <= rebound / 3.0 <= 0.444
    # A futsal ball dropped from 2 m on the court: 50-65 cm (Futsal Law 2).
    rebound, _ = _drop_rebound("futsal-court", preset="futsal")
    assert 0.50 <= rebound <= 0.65


def test_energy_never_increases_at_a_contact_of_a_flight():
    scenario = ko.penalty()
    rng = np.random.default_rng(3)
    n = 512
    kicks = ko.Kick.from_cli_units(rng.uniform(5, 35, n), rng.uniform(-20, 40, n),
                                   rng.uniform(-25, 25, n), rng.uniform(-12, 12, n),
                                   rng.uniform(-12, 12, n), np.zeros(n))
    # (The property test's settings in tests/test_law10.py: one compiled program for both.)
    f = ko.simulate_batch(kicks, scenario, None, ko.RK4(step_s=0.04, t_max_s=3.0),
                          save_samples=True)
    used = np.asarray(f.contact_surface) >= 0
    assert used.sum() > n  # many contacts: bounces, posts, the bar
    before = _energy(np.asarray(f.contact_velocity_in_mps), np.asarray(f.contact_spin_in_radps))
    after = _energy(np.asarray(f.contact_velocity_out_mps), np.asarray(f.contact_spin_out_radps))
    assert np.all(after[used] <= before[used] * (1 + 1e-9) + 1e-12)


def _frame(e, mu):
    return ko.frame_for("football", ko.FOOTBALL.goal, restitution=e, friction=mu)


SOURCED = [(e, mu) for e in FRAME_RESTITUTION_RANGE for mu in FRAME_FRICTION_RANGE]


def _first_circle_hit(start, velocity, centre, radius):
    # First time the straight (x, y) path of a drag-free ball is `radius` from an axis.
    p = np.asarray(start[:2]) - np.asarray(centre)
    v = np.asarray(velocity[:2])
    a, b, c = v @ v, 2 * p @ v, p @ p - radius * radius
    return (-b - math.sqrt(b * b - 4 * a * c)) / (2 * a)


@pytest.mark.parametrize("e,mu", SOURCED)
def test_in_off_the_post_is_a_goal_for_any_sourced_restitution_and_friction(e, mu):
    # Aimed 8 cm inside the right post's inner face at 1 m: it passes 15 cm from the post's
    # axis, 2 cm inside the ball's reach (6 + 11 cm).
    scenario = ko.penalty(frame=_frame(e, mu))
    kick = aimed_vacuum_kick(scenario, 3.66 - 0.08, 1.0)
    flight = ko.simulate(kick, scenario, ko.Vacuum())
    assert ko.Outcome(int(flight.outcome)) is ko.Outcome.GOAL
    assert int(flight.contact_surface[0]) == RIGHT_POST
    assert float(flight.depth_past_line_m) > 0.0
    # Where it met the post: the drag-free path's first approach to 0.17 m of the axis.
    start = np.asarray(scenario.ball_position_m)
    velocity = np.array([(3.58 - 0.0) / 0.5, 11.0 / 0.5, (1.0 - 0.11 + 0.5 * G * 0.25) / 0.5])
    t_hit = _first_circle_hit(start, velocity, (3.72, -0.06), 0.17)
    assert float(flight.contact_t_s[0]) == pytest.approx(t_hit, abs=1e-9)
    np.testing.assert_allclose(np.asarray(flight.contact_position_m[0]),
                               vacuum_path(start, velocity, t_hit), atol=1e-8)


@pytest.mark.parametrize("e,mu", SOURCED[::3])
def test_off_the_middle_of_the_post_and_out_is_woodwork(e, mu):
    # Aimed through the right post's axis: it comes straight back.
    scenario = ko.penalty(frame=_frame(e, mu))
    flight = ko.simulate(aimed_vacuum_kick(scenario, 3.72 * 11.0 / 10.94, 1.0), scenario,
                         ko.Vacuum())
    assert int(flight.contact_surface[0]) == RIGHT_POST
    assert ko.Outcome(int(flight.outcome)) is ko.Outcome.WOODWORK
    assert float(flight.depth_past_line_m) < 0.0
    assert float(flight.contact_velocity_out_mps[0, 1]) < 0.0  # back towards the pitch


def _bar_kick(scenario, miss_m, rising):
    """A drag-free kick at the bar, passing ``miss_m`` from its axis (0 = head-on) on the
    goal side (below it from in front, behind it from below)."""
    axis = np.array([-0.06, 2.50])  # (y, z)
    y0, z0 = float(scenario.ball_position_m[1]), float(scenario.ball_position_m[2])
    if not rising:  # from in front: the top of its arc level with the line, below the axis
        vz = math.sqrt(2 * G * (axis[1] - miss_m - z0))
        return kick_with_velocity(scenario, (0.0, -y0 / (vz / G), vz))

    # Steep, rising through the bar: the parabola at 75 deg through a point offset from the
    # axis by `miss_m` at right angles to the path there, on the goal side (larger y); its
    # launch speed in closed form, v^2 = g dy^2 / (2 cos^2 a (dy tan a - dz)), refined a few
    # times as the point moves with the path's direction.
    angle = math.radians(75.0)
    target = axis.copy()
    for _ in range(20):
        dy, dz = target[0] - y0, target[1] - z0
        v2 = G * dy * dy / (2 * math.cos(angle) ** 2 * (dy * math.tan(angle) - dz))
        vy, vz0 = math.sqrt(v2) * math.cos(angle), math.sqrt(v2) * math.sin(angle)
        t = dy / vy
        direction = np.array([vy, vz0 - G * t])
        direction /= np.linalg.norm(direction)
        target = axis + miss_m * np.array([direction[1], -direction[0]])
    return kick_with_velocity(scenario, (0.0, vy, vz0))


@pytest.mark.parametrize("rising", [False, True], ids=["from-in-front", "from-below"])
@pytest.mark.parametrize("e,mu", [SOURCED[0], SOURCED[-1]])
def test_in_off_the_bar_and_off_the_bar_and_out(rising, e, mu):
    frame = _frame(e, mu)
    scenario = (ko.spot("football", (0.0, -1.0), name="penalty", frame=frame) if rising
                else ko.penalty(frame=frame))
    into = ko.simulate(_bar_kick(scenario, 0.15, rising), scenario, ko.Vacuum())
    assert int(into.contact_surface[0]) == BAR
    assert ko.Outcome(int(into.outcome)) is ko.Outcome.GOAL
    out = ko.simulate(_bar_kick(scenario, 0.0, rising), scenario, ko.Vacuum())
    assert int(out.contact_surface[0]) == BAR
    assert ko.Outcome(int(out.outcome)) is ko.Outcome.WOODWORK
    assert float(out.depth_past_line_m) < 0.0


def test_crossing_after_a_bounce_is_differentiable():
    # A driven penalty that bounces once, 5-6 m out, and crosses the line in the air: the
    # crossing point and time, and the bounce's time, against central differences.
    scenario = ko.penalty()
    model = ko.default_model(scenario)
    base = jnp.array([24.0, math.radians(4.0), math.radians(3.0), 2 * math.pi * 2.0,
                      2 * math.pi * 1.0])

    @jax.jit
    def outputs(p):
        f = ko.simulate_unjitted(ko.Kick(*p, 0.0), scenario, model, ko.RK4())
        return jnp.concatenate([f.crossing_position_m[::2], f.crossing_t_s[None],
                                f.contact_t_s[:1], f.contact_count[None].astype(float)])

    out = np.asarray(outputs(base))
    assert out[-1] >= 1 and out[3] < out[2]  # bounced before it crossed
    jac = np.asarray(jax.jacfwd(outputs)(base))
    for i in range(5):
        step = 1e-5 * max(1.0, abs(float(base[i])))
        e = jnp.zeros(5).at[i].set(step)
        hi, lo = np.asarray(outputs(base + e)), np.asarray(outputs(base - e))
        assert hi[-1] == lo[-1] == out[-1]  # the same contacts on both sides
        fd = (hi - lo) / (2 * step)
        np.testing.assert_allclose(jac[:4, i], fd[:4], rtol=1e-5, atol=1e-7)


def test_edge_inputs():
    stay = ko.Kick(0.0, 0.0, 0.0)
    # A ball placed wholly behind the line inside the goal is in the goal.
    flight = ko.simulate(stay, ko.spot("football", (0.5, 0.6)), ko.Vacuum())
    assert ko.Outcome(int(flight.outcome)) is ko.Outcome.GOAL
    assert float(flight.depth_past_line_m) == pytest.approx(0.6 - R)
    assert ko.END_REASONS[int(flight.end_reason)] == "stopped" and float(flight.end_t_s) == 0.0
    # On the line (centre 5 cm past the rear edge): not wholly over it, not a goal.
    for y in (-0.05, 0.05):
        flight = ko.simulate(stay, ko.spot("football", (1.0, y)), ko.Vacuum())
        assert ko.Outcome(int(flight.outcome)) is ko.Outcome.SHORT
        assert float(flight.depth_past_line_m) == pytest.approx(y - R)
    # Touching the right post from in front, kicked into it: it bounces off at once.
    touching = ko.spot("football", (3.72, -0.06 - 0.17))
    flight = ko.simulate(kick_with_velocity(touching, (0.0, 5.0, 0.0)), touching, ko.Vacuum())
    assert int(flight.contact_surface[0]) == GROUND  # it starts on the grass
    assert int(flight.contact_surface[1]) == RIGHT_POST
    assert float(flight.contact_t_s[1]) == pytest.approx(0.0, abs=1e-12)
    assert float(flight.contact_velocity_out_mps[1, 1]) < 0.0
    with pytest.raises(ValueError, match="overlaps the goal frame"):
        ko.spot("football", (3.72, -0.06 - 0.16))
    # t_max shorter than the flight: it ends there, where the drag-free path is.
    scenario = ko.penalty()
    kick = aimed_vacuum_kick(scenario, 1.0, 1.0)
    flight = ko.simulate(kick, scenario, ko.Vacuum(), ko.RK4(t_max_s=0.3))
    assert ko.END_REASONS[int(flight.end_reason)] == "t-max"
    assert float(flight.end_t_s) == pytest.approx(0.3, abs=1e-12)
    velocity = np.array([2.0, 22.0, (1.0 - 0.11 + 0.5 * G * 0.25) / 0.5])
    np.testing.assert_allclose(np.asarray(flight.end_position_m),
                               vacuum_path(scenario.ball_position_m, velocity, 0.3), atol=1e-9)
    # Straight down into the grass at 10 m/s: it bounces straight up, e times as fast.
    down = ko.spot("football", (0.0, -20.0, 1.0))
    flight = ko.simulate(ko.Kick.from_cli_units(10.0, -90.0, 0.0), down, ko.Vacuum())
    v_in = math.sqrt(100.0 + 2 * G * (1.0 - R))
    e = float(down.surface.restitution)
    assert float(flight.contact_velocity_out_mps[0, 2]) == pytest.approx(e * v_in, rel=1e-9)
    assert abs(float(flight.contact_velocity_out_mps[0, 1])) < 1e-9
