"""Integrators against closed forms, each other, an independent scipy DOP853, and autodiff."""

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import kickopt as ko
from kickopt._flight import _simulate, simulate_unjitted

G = 9.81
NO_PLANES = jnp.zeros((0, 4))


def vacuum_closed_form(speed, elev_deg, azim_deg, start):
    """Goal-plane crossing of a drag-free ball from ``start`` (x, y, z), y < 0."""
    x0, y0, z0 = start
    h = np.array([-x0, -y0]) / math.hypot(x0, y0)
    a = math.radians(azim_deg)
    hx, hy = h[0] * math.cos(a) + h[1] * math.sin(a), -h[0] * math.sin(a) + h[1] * math.cos(a)
    e = math.radians(elev_deg)
    vx, vy, vz = speed * math.cos(e) * hx, speed * math.cos(e) * hy, speed * math.sin(e)
    t = -y0 / vy
    return t, x0 + vx * t, z0 + vz * t - 0.5 * G * t * t


@pytest.mark.parametrize("integrator", [ko.RK4(), ko.Diffrax()], ids=["rk4", "diffrax"])
@pytest.mark.parametrize(
    "kick,start",
    [((25.0, 10.0, 5.0), (0.0, -11.0, 0.11)), ((30.0, 12.0, -14.0), (-8.0, -24.0, 0.11))],
)
def test_vacuum_crossing_matches_closed_form(integrator, kick, start):
    scenario = ko.spot("football", start)
    flight = ko.simulate(ko.Kick.from_cli_units(*kick), scenario, ko.Vacuum(), integrator)
    t, x, z = vacuum_closed_form(*kick, start)
    assert bool(flight.crossed)
    assert abs(float(flight.crossing_t_s) - t) < 1e-9
    assert abs(float(flight.crossing_position_m[0]) - x) < 1e-9
    assert abs(float(flight.crossing_position_m[2]) - z) < 1e-9
    # The apex in closed form too.
    vz = kick[0] * math.sin(math.radians(kick[1]))
    assert abs(float(flight.apex_position_m[2]) - (start[2] + vz * vz / (2 * G))) < 1e-9


@pytest.mark.parametrize("integrator", [ko.RK4(), ko.Diffrax()], ids=["rk4", "diffrax"])
def test_vacuum_landing_matches_closed_form(integrator):
    # A ball that lands short: its first ground contact (centre back at z = r).
    scenario = ko.spot("football", (0.0, -40.0))
    flight = ko.simulate(ko.Kick.from_cli_units(15.0, 30.0, 0.0), scenario, ko.Vacuum(),
                         integrator)
    vy, vz = 15.0 * math.cos(math.radians(30.0)), 15.0 * math.sin(math.radians(30.0))
    assert abs(float(flight.landing_t_s) - 2 * vz / G) < 1e-9
    assert abs(float(flight.landing_position_m[1]) - (-40.0 + vy * 2 * vz / G)) < 1e-9


def _aero_reference(model, y0, y_plane=0.0):
    """Goal-plane crossing by scipy's DOP853 at rtol 1e-12 (an independent integrator)."""
    field = jax.jit(lambda y: model.vector_field(0.0, y))
    event = lambda t, y: y[1] - y_plane  # noqa: E731
    event.terminal = True
    sol = solve_ivp(lambda t, y: np.asarray(field(jnp.asarray(y))), (0.0, 5.0), np.asarray(y0),
                    method="DOP853", rtol=1e-12, atol=1e-12, events=event)
    return sol.t_events[0][0], sol.y_events[0][0]


def test_rk4_is_fourth_order():
    # At a time that is a node of every step size, halving the step divides the error by 16.
    scenario = ko.spot("football", (6.0, -24.0))
    model = ko.default_model(scenario)
    y0 = ko.launch_state(ko.Kick.from_cli_units(28.0, 18.0, 8.0, 5.0, 0.0),
                         scenario.ball_position_m)
    field = jax.jit(lambda y: model.vector_field(0.0, y))
    ref = solve_ivp(lambda t, y: np.asarray(field(jnp.asarray(y))), (0.0, 0.8), np.asarray(y0),
                    method="DOP853", rtol=1e-13, atol=1e-13).y[:, -1]
    no_ground = ko.Events(NO_PLANES, jnp.asarray(-100.0))
    errors = []
    for step in (0.16, 0.08, 0.04, 0.02):
        sol = ko.RK4(step_s=step, t_max_s=0.8).solve(model, y0, no_ground)
        errors.append(float(jnp.linalg.norm(sol.end_state[:3] - ref[:3])))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 14.0) & (ratios < 18.0)), (errors, ratios)


def _random_kicks(n, seed):
    rng = np.random.default_rng(seed)
    return ko.Kick(
        jnp.asarray(rng.uniform(22.0, 34.0, n)),
        jnp.deg2rad(jnp.asarray(rng.uniform(8.0, 22.0, n))),
        jnp.deg2rad(jnp.asarray(rng.uniform(-15.0, 15.0, n))),
        2 * jnp.pi * jnp.asarray(rng.uniform(-10.0, 10.0, n)),
        2 * jnp.pi * jnp.asarray(rng.uniform(-3.0, 3.0, n)),
        jnp.zeros(n),
    )


def test_rk4_and_diffrax_agree_within_a_millimetre():
    scenario = ko.spot("football", (-5.0, -22.0))
    model = ko.default_model(scenario)
    kicks = _random_kicks(100, seed=1)
    # Jitted whole: eager vmap would dispatch the integrators' surrounding ops one by one.
    run = lambda integ: jax.jit(jax.vmap(  # noqa: E731
        lambda k: _simulate(k, scenario, model, integ, False)
    ))(kicks)
    a, b = run(ko.RK4()), run(ko.Diffrax())
    np.testing.assert_array_equal(np.asarray(a.crossed), np.asarray(b.crossed))
    assert int(a.crossed.sum()) > 70
    gap = jnp.linalg.norm(a.crossing_position_m - b.crossing_position_m, axis=-1)
    assert float(jnp.nanmax(gap)) < 1e-3
    np.testing.assert_array_equal(np.asarray(a.outcome), np.asarray(b.outcome))


def test_rk4_default_step_meets_the_millimetre_against_dop853():
    scenario = ko.spot("football", (10.0, -25.0))
    model = ko.default_model(scenario)
    kick = ko.Kick.from_cli_units(31.0, 12.0, 2.0, 6.0, -2.0)
    y0 = ko.launch_state(kick, scenario.ball_position_m)
    t_ref, ref = _aero_reference(model, y0)
    for integ in (ko.RK4(), ko.Diffrax()):
        flight = ko.simulate(kick, scenario, model, integ)
        assert float(jnp.linalg.norm(flight.crossing_position_m - ref[:3])) < 1e-6
        assert abs(float(flight.crossing_t_s) - t_ref) < 1e-8


KICK_FIELDS = ["speed_mps", "elevation_rad", "azimuth_rad", "sidespin_radps", "topspin_radps"]


@pytest.mark.parametrize(
    "integrator",
    [ko.RK4(), ko.Diffrax(adjoint=diffrax.ForwardMode())],
    ids=["rk4", "diffrax"],
)
def test_jacfwd_matches_central_differences(integrator):
    scenario = ko.spot("football", (4.0, -20.0))
    model = ko.default_model(scenario)
    # A goal whose margin is set by the bar (away from the opening's corner kinks).
    base = jnp.array([26.0, math.radians(16.0), math.radians(4.0), 2 * math.pi * 5.0,
                      2 * math.pi * 1.5])

    @jax.jit
    def outputs(p):
        kick = ko.Kick(*p, 0.0)
        f = _simulate(kick, scenario, model, integrator, False)
        return jnp.concatenate([f.crossing_position_m[::2], f.margin_m[None], f.crossing_t_s[None]])

    jac = np.asarray(jax.jacfwd(outputs)(base))
    for i, name in enumerate(KICK_FIELDS):
        step = 1e-5 * max(1.0, abs(float(base[i])))
        e = jnp.zeros(5).at[i].set(step)
        fd = (np.asarray(outputs(base + e)) - np.asarray(outputs(base - e))) / (2 * step)
        np.testing.assert_allclose(jac[:, i], fd, rtol=1e-5, atol=1e-7, err_msg=name)


def test_reverse_mode_gradient_matches_forward_mode():
    scenario = ko.spot("football", (4.0, -20.0))
    model = ko.default_model(scenario)
    base = jnp.array([26.0, math.radians(16.0), math.radians(4.0), 30.0, 8.0])

    def margin(p):
        return _simulate(ko.Kick(*p, 0.0), scenario, model, ko.RK4(), False).margin_m

    np.testing.assert_allclose(jax.jit(jax.grad(margin))(base), jax.jit(jax.jacfwd(margin))(base),
                               rtol=1e-10)


def test_vmap_equals_python_loop():
    scenario = ko.penalty()
    model = ko.default_model(scenario)
    kicks = _random_kicks(6, seed=3)
    batched = jax.vmap(lambda k: _simulate(k, scenario, model, ko.RK4(), False))(kicks)
    for i in range(6):
        single = ko.simulate(jax.tree.map(lambda a, i=i: a[i], kicks), scenario, model)
        np.testing.assert_allclose(batched.crossing_position_m[i], single.crossing_position_m,
                                   rtol=1e-12, atol=1e-12)
        assert int(batched.outcome[i]) == int(single.outcome)


def test_simulate_compiles_once_for_new_kick_values():
    scenario = ko.penalty()
    model = ko.default_model(scenario)
    traced = eqx.filter_jit(eqx.debug.assert_max_traces(simulate_unjitted, max_traces=1))
    for speed in (20.0, 24.0, 31.0):
        traced(ko.Kick.from_cli_units(speed, 8.0, 3.0, 1.0, 0.0), scenario, model, ko.RK4())


def test_programs_have_no_host_callbacks():
    # Host callbacks would keep the CLI's programs out of the persistent compilation cache.
    scenario = ko.free_kick("football", (3.0, -21.0))
    kick = ko.Kick.from_cli_units(25.0, 15.0, 2.0, 5.0, 0.0)
    for integ in (ko.RK4(), ko.Diffrax()):
        text = eqx.filter_jit(simulate_unjitted).lower(
            kick, scenario, ko.default_model(scenario), integ, False).as_text()
        assert "callback" not in text
