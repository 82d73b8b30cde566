"""Physics: directions of each effect, published measurements, the seed-corner reproduction."""

import math

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import seed_corner_reference

import kickopt as ko

NO_PLANES = jnp.zeros((0, 4))


def _cross(kick, scenario=None, model=None):
    scenario = ko.penalty() if scenario is None else scenario
    model = ko.default_model(scenario) if model is None else model
    flight = ko.simulate(ko.Kick.from_cli_units(*kick), scenario, model)
    assert bool(flight.crossed)
    return np.asarray(flight.crossing_position_m)


def test_drag_shortens_range():
    scenario = ko.spot("football", (0.0, -40.0))
    kick = ko.Kick.from_cli_units(22.0, 25.0, 0.0)
    vac = ko.simulate(kick, scenario, ko.Vacuum())
    air = ko.simulate(kick, scenario, ko.default_model(scenario))
    # Where each first lands (the flight goes on, bouncing and rolling, after that).
    assert float(air.landing_position_m[1]) < float(vac.landing_position_m[1]) - 5.0
    assert float(vac.landing_position_m[1]) < 0.0


def test_positive_sidespin_curls_left():
    x0 = _cross((25.0, 8.0, 0.0, 0.0, 0.0))[0]
    x_pos = _cross((25.0, 8.0, 0.0, 6.0, 0.0))[0]
    x_neg = _cross((25.0, 8.0, 0.0, -6.0, 0.0))[0]
    assert abs(x0) < 1e-9
    assert x_pos < -0.2 and x_neg > 0.2  # left is -x for a kick at the goal
    assert x_pos == pytest.approx(-x_neg, rel=1e-9)  # mirror symmetry


def test_topspin_dips_and_backspin_floats():
    z0 = _cross((25.0, 12.0, 0.0, 0.0, 0.0))[2]
    assert _cross((25.0, 12.0, 0.0, 0.0, 4.0))[2] < z0 - 0.1
    assert _cross((25.0, 12.0, 0.0, 0.0, -4.0))[2] > z0 + 0.1


def test_riflespin_has_no_magnus_force_at_launch():
    # Spin along the velocity gives no Magnus force (and no spin-ratio drag change). Later in
    # flight the velocity turns away from the fixed spin axis, which then curls the ball.
    scenario = ko.penalty()
    model = ko.default_model(scenario)
    plain = ko.launch_state(ko.Kick.from_cli_units(25.0, 8.0, 3.0), scenario.ball_position_m)
    rifle = ko.launch_state(ko.Kick.from_cli_units(25.0, 8.0, 3.0, 0.0, 0.0, 8.0),
                            scenario.ball_position_m)
    np.testing.assert_allclose(model.vector_field(0.0, rifle)[3:6],
                               model.vector_field(0.0, plain)[3:6], rtol=1e-12, atol=1e-12)
    assert float(jnp.linalg.norm(rifle[6:])) == pytest.approx(2 * math.pi * 8.0)


def test_wind_pushes():
    scenario = ko.spot("football", (0.0, -25.0))
    kick = (27.0, 14.0, 0.0)
    still = _cross(kick, scenario)
    crosswind = _cross(kick, scenario, ko.Aero(wind_mps=jnp.array([5.0, 0.0, 0.0])))
    headwind = _cross(kick, scenario, ko.Aero(wind_mps=jnp.array([0.0, -5.0, 0.0])))
    assert crosswind[0] > still[0] + 0.1
    assert headwind[2] != pytest.approx(still[2], abs=0.05)


def test_mencke_2020_no_spin_soccer_ball():
    # Mencke, Salewski, Trinhammer & Adler (2020), Am. J. Phys. 88, 934: a non-spinning soccer
    # ball launched at 11.0 m/s forward and 10.2 m/s up from 0.024 m peaks at 4.59 m about
    # 9.2 m downrange and is back down to 0.05 m at 17.73 m.
    model = ko.Aero.for_ball(ko.Ball(radius_m=0.11, mass_kg=0.43))
    y0 = jnp.array([0.0, 0.0, 0.024, 0.0, 11.0, 10.2, 0.0, 0.0, 0.0])
    sol = ko.RK4(step_s=0.001).solve(model, y0, ko.Events(NO_PLANES, jnp.asarray(0.05)))
    assert bool(sol.landed)
    assert float(sol.apex_state[2]) == pytest.approx(4.59, abs=0.2)
    assert float(sol.apex_state[1]) == pytest.approx(9.2, abs=0.5)
    assert float(sol.end_state[1]) == pytest.approx(17.73, abs=0.3)


def test_goff_carre_2009_constant_drag_range_ratio():
    # Goff & Carré (2009), Am. J. Phys. 77, 1020: 18 m/s at 22 deg with C_D = 0.2 and
    # rho A / 2m = 0.0530 /m flies 0.86 +- 0.02 of the vacuum range.
    model = ko.Aero.for_ball(ko.FOOTBALL.ball, drag=ko.ConstantDrag(0.2))
    assert float(model.drag_factor_per_m) == pytest.approx(0.0530, abs=5e-4)
    speed, angle = 18.0, math.radians(22.0)
    y0 = jnp.array([0.0, 0.0, 0.11, 0.0, speed * math.cos(angle), speed * math.sin(angle),
                    0.0, 0.0, 0.0])
    sol = ko.RK4(step_s=0.001).solve(model, y0, ko.Events(NO_PLANES, jnp.asarray(0.11)))
    ratio = float(sol.end_state[1]) / (speed**2 * math.sin(2 * angle) / 9.81)
    assert ratio == pytest.approx(0.86, abs=0.02)


@pytest.mark.parametrize("speed", [23.0, 29.5, 35.0])
def test_seed_corner_reproduction_numbers(speed):
    # psi = theta = 45 deg, gamma = 83 deg, start (1, 0, 0) in the paper's frame, 3 s.
    apex, apex_t, end, landed = seed_corner_reference(speed)
    psi = theta = math.radians(45.0)
    direction = jnp.array([math.cos(psi) * math.cos(theta), math.cos(psi) * math.sin(theta),
                           math.sin(psi)])
    y0 = jnp.concatenate([jnp.array([1.0, 0.0, 0.0]), speed * direction, jnp.zeros(3)])
    sol = ko.RK4(step_s=0.001, t_max_s=3.0).solve(
        ko.SeedCorner(), y0, ko.Events(NO_PLANES, jnp.asarray(0.0))
    )
    np.testing.assert_allclose(sol.apex_state[:3], apex, atol=1e-6)
    assert float(sol.apex_t_s) == pytest.approx(apex_t, abs=1e-6)
    np.testing.assert_allclose(sol.end_state[:3], end, atol=1e-6)
    assert bool(sol.landed) is landed
    # The paper puts the goal 31.35-38.65 m from the corner along the goal line; no kick gets
    # within 31 m of the corner along either axis, so none of them reaches the goal.
    assert float(jnp.max(jnp.abs(sol.end_state[:2]))) < 31.0


def test_seed_corner_implied_radius():
    from kickopt._models import SEED_CORNER_IMPLIED_RADIUS_M

    assert SEED_CORNER_IMPLIED_RADIUS_M == pytest.approx(0.22, abs=5e-4)


def test_isa_density():
    assert ko.isa_air_density(0.0, 20.0) == pytest.approx(1.204, abs=2e-3)
    assert ko.isa_air_density(0.0, 15.0) == pytest.approx(1.225, abs=2e-3)  # ISA sea level
    assert ko.isa_air_density(2240.0, 15.0) < 1.0  # Mexico City
    with pytest.raises(ValueError, match="altitude"):
        ko.isa_air_density(20000.0)


def test_drag_law_is_smooth_and_matches_goff_carre_away_from_the_switch():
    law = ko.GoffCarreDrag()
    # eq. 3, no spin, at and far from the crisis
    assert float(law(jnp.asarray(12.19), jnp.asarray(0.0))) == pytest.approx(
        0.155 + 0.173, abs=1e-3)
    assert float(law(jnp.asarray(30.0), jnp.asarray(0.0))) == pytest.approx(0.155, abs=1e-3)
    # eq. 4 well inside its domain
    assert float(law(jnp.asarray(25.0), jnp.asarray(0.25))) == pytest.approx(
        0.4127 * 0.25**0.3056, abs=1e-3)
    import jax

    grads = jax.vmap(jax.grad(lambda v, s: law(v, s), argnums=(0, 1)))(
        jnp.linspace(5.0, 35.0, 301), jnp.linspace(0.0, 0.5, 301))
    assert all(bool(jnp.all(jnp.isfinite(g))) for g in grads)


def test_lift_law_matches_bray_kerwin_range():
    # Bray & Kerwin (2003) measured C_L 0.23-0.29 on free kicks (S about 0.2-0.3).
    lift = ko.SaturatingLift()
    assert 0.23 <= float(lift(jnp.asarray(0.2))) <= 0.29
